"""Rough terrain of the velocity tasks: a heightfield of tiles (one terrain type per
column, difficulty growing along x), generated with numpy from a seed, put into the
robot's scene with mujoco.MjSpec (the robot files stay untouched), and sampled in JAX
for the privileged height scan and for terrain-relative base heights."""

from __future__ import annotations

import dataclasses
import os

import jax.numpy as jp
import ml_collections
import mujoco
import numpy as np

from envs.checks import check, check_range

TERRAIN_TYPES = ("random_noise", "pyramid_slope", "inverted_pyramid_slope",
                 "pyramid_stairs", "inverted_pyramid_stairs")

# Geom types MJX can collide with a heightfield (mjx/_src/collision_driver.py).
HFIELD_COLLIDABLE = (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE,
                     mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_MESH)


def default_terrain_config() -> ml_collections.ConfigDict:
  return ml_collections.ConfigDict(dict(
      enabled=False,
      seed=0,
      types=TERRAIN_TYPES,
      num_levels=5,            # difficulty levels along x, 0 = easiest
      tile_size=8.0,           # m, square tiles
      horizontal_scale=0.1,    # m between height samples of the field
      border=2.0,              # m of flat ground around the tiles
      platform_size=2.0,       # m, flat square at each tile centre (spawn pad)
      max_slope=0.4,           # rise/run at the hardest level
      step_height=(0.05, 0.16),  # m, easiest and hardest stair step
      step_width=0.35,         # m
      noise_amplitude=(0.02, 0.07),  # m, easiest and hardest random noise
      max_spawn_level=4,       # spawn on levels 0..max_spawn_level (uniformly)
      # Isaac Lab's terrain_levels_vel: at each episode's end an env moves up a level when
      # it walked farther than half a tile, down when it walked less than half its
      # commanded distance; max_spawn_level bounds the first levels
      curriculum=False,
      scan_x=(-0.5, 0.5, 11),  # height-scan grid in the base yaw frame: start, stop, n
      scan_y=(-0.3, 0.3, 7),
  ))


def check_terrain_config(tr: ml_collections.ConfigDict) -> None:
  """The `terrain` section."""
  check(not tr.curriculum or tr.enabled, "terrain.curriculum", tr.curriculum,
        "False unless terrain.enabled")
  if not tr.enabled:
    return
  bad = [k for k in tr.types if k not in TERRAIN_TYPES]
  check(len(tr.types) >= 1 and not bad, "terrain.types", tuple(tr.types),
        f"a non-empty subset of {list(TERRAIN_TYPES)}")
  check(isinstance(tr.num_levels, int) and tr.num_levels >= 1, "terrain.num_levels",
        tr.num_levels, "an integer >= 1")
  check(tr.horizontal_scale > 0, "terrain.horizontal_scale", tr.horizontal_scale, "> 0")
  check(0 < tr.platform_size < tr.tile_size, "terrain.platform_size", tr.platform_size,
        f"(0, terrain.tile_size={tr.tile_size})")
  check(tr.border >= 0, "terrain.border", tr.border, ">= 0")
  check(tr.max_slope >= 0, "terrain.max_slope", tr.max_slope, ">= 0")
  check_range("terrain.step_height", tr.step_height, lower=0.0)
  check(tr.step_width > 0, "terrain.step_width", tr.step_width, "> 0")
  check_range("terrain.noise_amplitude", tr.noise_amplitude, lower=0.0)
  check(0 <= tr.max_spawn_level < tr.num_levels, "terrain.max_spawn_level",
        tr.max_spawn_level, f"[0, terrain.num_levels-1={tr.num_levels - 1}]")
  for k in ("scan_x", "scan_y"):
    v = tr[k]
    check(len(v) == 3 and v[0] <= v[1] and int(v[2]) >= 1, f"terrain.{k}", v,
          "(start, stop, count) with start <= stop and count >= 1")


@dataclasses.dataclass(frozen=True)
class Terrain:
  """A generated field: heights[iy, ix] in metres at x = x0 + ix*dx, y = y0 + iy*dy."""

  heights: np.ndarray
  x0: float
  y0: float
  spacing: float
  tile_centers: np.ndarray  # (num_levels, num_types, 2) world xy of each tile centre
  tile_center_heights: np.ndarray  # (num_levels, num_types)

  @property
  def extent(self) -> tuple[float, float]:
    ny, nx = self.heights.shape
    return (nx - 1) * self.spacing, (ny - 1) * self.spacing


def _tile(kind: str, difficulty: float, n: int, cfg, rng: np.random.Generator) -> np.ndarray:
  """Heights (n, n) of one tile; its central platform is at height 0 for pyramids."""
  h = cfg.horizontal_scale
  coords = (np.arange(n) - (n - 1) / 2) * h
  xx, yy = np.meshgrid(coords, coords)
  # Chebyshev distance from the platform edge: the pyramids are square.
  dist = np.clip(np.maximum(np.abs(xx), np.abs(yy)) - cfg.platform_size / 2, 0.0, None)
  if kind == "random_noise":
    amp = cfg.noise_amplitude[0] + difficulty * (cfg.noise_amplitude[1] - cfg.noise_amplitude[0])
    tile = rng.uniform(-amp, amp, size=(n, n))
    tile[dist == 0] = 0.0
    return tile
  if kind in ("pyramid_slope", "inverted_pyramid_slope"):
    tile = -difficulty * cfg.max_slope * dist  # platform on top, slopes go down
    return -tile if kind.startswith("inverted") else tile
  if kind in ("pyramid_stairs", "inverted_pyramid_stairs"):
    step = cfg.step_height[0] + difficulty * (cfg.step_height[1] - cfg.step_height[0])
    tile = -step * np.ceil(dist / cfg.step_width)
    return -tile if kind.startswith("inverted") else tile
  raise ValueError(f"terrain.types: unknown type {kind!r}; allowed: {list(TERRAIN_TYPES)}")


def generate(cfg: ml_collections.ConfigDict) -> Terrain:
  """Deterministic field from `cfg.seed`: levels along x, types along y, flat border."""
  rng = np.random.default_rng(cfg.seed)
  n = int(round(cfg.tile_size / cfg.horizontal_scale)) + 1
  nb = int(round(cfg.border / cfg.horizontal_scale))
  levels, types = cfg.num_levels, len(cfg.types)
  nx = nb * 2 + levels * (n - 1) + 1
  ny = nb * 2 + types * (n - 1) + 1
  heights = np.zeros((ny, nx))
  for lv in range(levels):
    difficulty = lv / max(levels - 1, 1)
    for ty, kind in enumerate(cfg.types):
      tile = _tile(kind, difficulty, n, cfg, rng)
      ix, iy = nb + lv * (n - 1), nb + ty * (n - 1)
      heights[iy:iy + n, ix:ix + n] = tile
  spacing = cfg.horizontal_scale
  x0 = -(nx - 1) * spacing / 2
  y0 = -(ny - 1) * spacing / 2
  centers = np.zeros((levels, types, 2))
  center_heights = np.zeros((levels, types))
  for lv in range(levels):
    for ty in range(types):
      ix, iy = nb + lv * (n - 1) + (n - 1) // 2, nb + ty * (n - 1) + (n - 1) // 2
      centers[lv, ty] = (x0 + ix * spacing, y0 + iy * spacing)
      center_heights[lv, ty] = heights[iy, ix]
  return Terrain(heights, x0, y0, spacing, centers, center_heights)


def next_level(level: jp.ndarray, walked: jp.ndarray, commanded: jp.ndarray,
               tile_size: float, num_levels: int, random_level: jp.ndarray) -> jp.ndarray:
  """The terrain level after an episode that walked `walked` m from its spawn point and
  was commanded `commanded` m (its planar command speeds integrated over the episode).
  Past the hardest level an env goes to `random_level`, as in Isaac Lab, so that solved
  envs keep the easier levels in the batch."""
  up = walked > tile_size / 2
  down = (walked < 0.5 * commanded) & ~up
  level = level + up.astype(level.dtype) - down.astype(level.dtype)
  return jp.where(level >= num_levels, random_level, jp.maximum(level, 0))


def floor_geom_name(spec: mujoco.MjSpec) -> str:
  """The single plane geom of the world body: the robot files' flat floor."""
  planes = [g for g in spec.worldbody.geoms if g.type == mujoco.mjtGeom.mjGEOM_PLANE]
  if len(planes) != 1:
    raise ValueError(f"expected exactly one plane geom (the floor) in the world body, "
                     f"found {len(planes)}")
  if not planes[0].name:
    planes[0].name = "floor"
  return planes[0].name


def rough_scene(scene: str | os.PathLike | mujoco.MjSpec, terrain: Terrain) -> mujoco.MjModel:
  """The robot scene (an MJCF path or an MjSpec, edited in place) with its floor plane
  replaced by the terrain heightfield. The floor keeps its name, so explicit floor-foot
  <pair>s now target the heightfield."""
  spec = scene if isinstance(scene, mujoco.MjSpec) else mujoco.MjSpec.from_file(str(scene))
  name = floor_geom_name(spec)
  floor = next(g for g in spec.worldbody.geoms if g.name == name)
  hmin, hmax = float(terrain.heights.min()), float(terrain.heights.max())
  span = max(hmax - hmin, 1e-3)
  extent_x, extent_y = terrain.extent
  ny, nx = terrain.heights.shape
  spec.add_hfield(name="terrain", nrow=ny, ncol=nx,
                  size=[extent_x / 2, extent_y / 2, span, 1.0],
                  userdata=((terrain.heights - hmin) / span).ravel().tolist())
  floor.type = mujoco.mjtGeom.mjGEOM_HFIELD
  floor.hfieldname = "terrain"
  floor.pos = [terrain.x0 + extent_x / 2, terrain.y0 + extent_y / 2, hmin]
  model = spec.compile()
  _check_hfield_pairs(model, model.geom(name).id)
  return model


def _check_hfield_pairs(model: mujoco.MjModel, floor_id: int) -> None:
  """Fails when a geom that touches the floor is of a type MJX cannot collide with an
  heightfield (MJX would raise a less helpful error at put_model)."""
  pairs = zip(model.pair_geom1, model.pair_geom2)
  others = [int(g2 if g1 == floor_id else g1) for g1, g2 in pairs if floor_id in (g1, g2)]
  for g in range(model.ngeom):
    if g != floor_id and ((model.geom_contype[g] & model.geom_conaffinity[floor_id]) or
                          (model.geom_conaffinity[g] & model.geom_contype[floor_id])):
      others.append(g)
  bad = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or str(g) for g in set(others)
         if model.geom_type[g] not in [int(t) for t in HFIELD_COLLIDABLE]]
  if bad:
    raise ValueError(f"geoms {bad} collide with the floor but MJX has no heightfield "
                     f"collision for their type; use spheres, capsules or boxes")


def height_at(heights: jp.ndarray, x0: float, y0: float, spacing: float,
              xy: jp.ndarray) -> jp.ndarray:
  """Bilinear terrain height at world points xy (..., 2); outside the field the edge."""
  ny, nx = heights.shape
  fx = jp.clip((xy[..., 0] - x0) / spacing, 0.0, nx - 1.000001)
  fy = jp.clip((xy[..., 1] - y0) / spacing, 0.0, ny - 1.000001)
  ix, iy = jp.floor(fx).astype(jp.int32), jp.floor(fy).astype(jp.int32)
  tx, ty = fx - ix, fy - iy
  h00 = heights[iy, ix]
  h01 = heights[iy, ix + 1]
  h10 = heights[iy + 1, ix]
  h11 = heights[iy + 1, ix + 1]
  return (h00 * (1 - tx) * (1 - ty) + h01 * tx * (1 - ty) + h10 * (1 - tx) * ty + h11 * tx * ty)


def scan_points(cfg: ml_collections.ConfigDict) -> np.ndarray:
  """(n, 2) height-scan offsets in the base yaw frame, x-major."""
  xs = np.linspace(*cfg.scan_x[:2], int(cfg.scan_x[2]))
  ys = np.linspace(*cfg.scan_y[:2], int(cfg.scan_y[2]))
  return np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
