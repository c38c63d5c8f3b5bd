"""Cost of SPR's augmentation noise on this device: jax.random.normal over one minibatch
step's SPR inputs (6 x 32,768 rows of Oli's 520-wide encoder input), alone and feeding the
encoder's first layer, per PRNG implementation: Threefry (JAX's partitionable default, one
hash per 32-bit word), Threefry's original mode (both words of a hash) and rbg. Medians of
timed calls after warm-up. The trainer keeps the default: neither other mode made the
noise that feeds the first layer cheaper in float32 (docs/performance.md).

  python scripts/bench_rng.py [--rows 196608] [--dim 520] [--repeats 20]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import jax
import jax.numpy as jnp


def _median_ms(fn, *args, repeats):
  jax.block_until_ready(fn(*args))
  jax.block_until_ready(fn(*args))
  times = []
  for _ in range(repeats):
    start = time.perf_counter()
    jax.block_until_ready(fn(*args))
    times.append(time.perf_counter() - start)
  return 1e3 * statistics.median(times)


def _key(rng, impl):
  if impl.startswith("threefry"):
    return rng
  return jax.random.wrap_key_data(jax.random.bits(rng, (4,), jnp.uint32), impl=impl)


def _normal(rng, impl, shape, dtype):
  with jax.threefry_partitionable(impl != "threefry_original"):
    return jax.random.normal(_key(rng, impl), shape, dtype)


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument("--rows", type=int, default=6 * 32768)
  parser.add_argument("--dim", type=int, default=520)
  parser.add_argument("--hidden", type=int, default=512)
  parser.add_argument("--repeats", type=int, default=20)
  args = parser.parse_args()
  rng = jax.random.PRNGKey(0)
  x = jax.random.normal(rng, (args.rows, args.dim))
  w = jax.random.normal(rng, (args.dim, args.hidden)) / args.dim ** 0.5
  rows = {"device": str(jax.devices()[0].device_kind), "jax": jax.__version__,
          "rows": args.rows, "dim": args.dim}
  matmul = jax.jit(lambda x, w: jnp.dot(x, w))
  rows["first_layer_only_ms"] = _median_ms(matmul, x, w, repeats=args.repeats)
  for impl in ("threefry", "threefry_original", "rbg"):
    for dtype in (jnp.float32, jnp.bfloat16):
      name = f"{impl}_{jnp.dtype(dtype).name}"
      normal = jax.jit(lambda k, impl=impl, dtype=dtype: _normal(
          k, impl, (args.rows, args.dim), dtype))
      noisy = jax.jit(lambda k, x, w, impl=impl, dtype=dtype: jnp.dot(
          x + _normal(k, impl, x.shape, dtype).astype(x.dtype), w))
      rows[f"normal_{name}_ms"] = _median_ms(normal, rng, repeats=args.repeats)
      rows[f"noise_then_first_layer_{name}_ms"] = _median_ms(noisy, rng, x, w,
                                                             repeats=args.repeats)
  print(json.dumps(rows, indent=1))


if __name__ == "__main__":
  main()
