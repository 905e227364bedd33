"""Bit-identity claims at the optimisation level users run: a chunked sweep equals one scan, a
resumed sweep equals the uninterrupted one, and a sharded sweep equals the unsharded one.

The first two hold whatever the sizes (every chunk runs one program). The third is checked on
the small NSGA-II below: sharding hands each device a smaller batch of runs, and at larger
sizes XLA can pick other kernels for it, which round differently (see the runner's
docstring), so a sharded UAV sweep of 30 runs of 100 is the same search, not the same bits.

The suite compiles with XLA's backend optimisation level 0 (conftest.py), which users never
run; a fusion or a reassociation that only the default level performs could break an
identity there alone. So one subprocess, with ``XLA_FLAGS`` holding only
``--xla_force_host_platform_device_count=4`` (the default optimisation level, four CPU
devices) and ``JAX_PLATFORMS=cpu``, runs every side of every comparison: both sides on the
same platform, in the same process. Two tiny configurations keep the default level's slower
compiles to four programs: NSGA-II on CONSTR (population 8, 6 generations, 6 runs, padded to 8
over the 4 devices when sharded: one scan, and sharded calls of one generation each) and ANSGA-III-PPS
on scenario 1 as the CLI runs it (population 8, 6 generations, 6 runs, unsharded: one scan,
chunked). Each chunked program runs both the interrupted sweep and its resume. NSGA-II is
interrupted from its progress callback while sharded (so a program with a host callback is
compared too, and the callback's error must reach the caller as itself); the UAV sweep is
killed after its first checkpoint, which keeps both of its programs in the persistent cache
(XLA does not keep a program with a host callback there).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

GENS = 6

_CHILD = textwrap.dedent("""
    import json, os, sys
    import jax
    import numpy as np
    from uavjax.engine import runner

    # The suite's persistent cache (conftest.py), for the default level's programs too.
    jax.config.update("jax_compilation_cache_dir", os.environ["UAVJAX_CACHE_DIR"])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    assert len(jax.devices()) == 4 and jax.devices()[0].platform == "cpu", jax.devices()
    seen = []
    _orig = runner._mesh_for

    def spy(runs):
        mesh, padded = _orig(runs)
        seen.append({"mesh_devices": None if mesh is None else int(mesh.devices.size),
                     "padded": padded})
        return mesh, padded

    runner._mesh_for = spy
    from uavjax.engine import benchmarks, registry
    from uavjax.engine.runner import run_algorithm

    out, gens = sys.argv[1], int(sys.argv[2])
    alg = registry.build("nsga2", benchmarks.constr(), 8, gens)
    got = {}

    def keep(tag, r):
        got.update({f"{tag}/x": r.decisions, f"{tag}/f": r.objectives, f"{tag}/cv": r.cv,
                    **{f"{tag}/hist_{k}": v for k, v in r.history.items()}})

    keep("one", run_algorithm(alg, gens, runs=6, seed=0, shard=False))

    class Stop(Exception):
        pass

    def boom(done, total):
        if done == 2:
            raise Stop()

    def quiet(done, total):  # with progress too, the resume reuses the interrupted program
        pass

    # Sharded over the 4 devices, in calls of one generation (XLA inlines a loop of one trip,
    # so the runner runs two, the second masked): interrupted from the progress callback,
    # which a sharded sweep lets finish its call and save before the error reaches the caller
    # as itself (a device stopping alone would hang the others' collectives until XLA aborts
    # the process), then resumed from that checkpoint. Equal to one unsharded scan, this is
    # "chunked = one scan", "resumed = uninterrupted" and "sharded = unsharded" at once (each
    # apart would cost one more compile; the UAV sweep below checks a last chunk that runs
    # past the end).
    try:
        run_algorithm(alg, gens, runs=6, seed=0, chunk=1, checkpoint_dir=sys.argv[3],
                      progress=boom)
        raise SystemExit("the interrupted run was not interrupted")
    except Stop:
        pass
    with np.load(sys.argv[3] + "/checkpoint.npz") as saved:
        assert json.loads(bytes(saved["meta"]).decode())["t"] == 2
    keep("resumed", run_algorithm(alg, gens, runs=6, seed=0, chunk=1, checkpoint_dir=sys.argv[3],
                                  resume=True, progress=quiet))

    # The UAV algorithm as the CLI builds it (optimize's problem, seeded initial population,
    # HV record), unsharded as on one device, without progress: one scan, then chunks of 4
    # killed right after the first checkpoint is written (as the CLI test kills its sweep)
    # and resumed. Two compiles, both kept by the persistent cache (a program with a host
    # callback is not).
    from uavjax.algorithms.uav import HV_REF
    from uavjax.api import as_problem, with_init

    uprob = with_init(as_problem("scenario1"), "seeded", 8)
    ualg = registry.build("ansga3-pps", uprob, 8, gens)

    def uav(**kw):
        return run_algorithm(ualg, gens, runs=6, seed=0, hv_ref=HV_REF, problem=uprob,
                             shard=False, **kw)

    keep("uav_one", uav())
    save = runner._Checkpoint.save

    def save_then_die(self, t, state, history):
        save(self, t, state, history)
        raise Stop()

    runner._Checkpoint.save = save_then_die
    try:
        uav(chunk=4, checkpoint_dir=sys.argv[4])
        raise SystemExit("the killed UAV run was not killed")
    except Stop:
        pass
    runner._Checkpoint.save = save
    keep("uav_resumed", uav(chunk=4, checkpoint_dir=sys.argv[4], resume=True))
    np.savez(out, **got)
    print("SEEN" + json.dumps(seen))
""")


@pytest.fixture(scope="module")
def child(tmp_path_factory):
    d = tmp_path_factory.mktemp("identity")
    env = dict(os.environ)
    env["XLA_FLAGS"] = "--xla_force_host_platform_device_count=4"
    env["JAX_PLATFORMS"] = "cpu"
    p = subprocess.run([sys.executable, "-c", _CHILD, str(d / "out.npz"), str(GENS), str(d / "ckpt"),
                        str(d / "ckpt-uav")],
                       env=env, capture_output=True, text=True, timeout=1200)
    assert p.returncode == 0, p.stderr[-3000:]
    seen = json.loads(p.stdout.split("SEEN", 1)[1])
    with np.load(d / "out.npz") as data:
        arrays = {k: data[k] for k in data.files}
    return seen, arrays


def _side(arrays, tag):
    return {k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith(tag + "/")}


def _assert_identical(arrays, a, b):
    x, y = _side(arrays, a), _side(arrays, b)
    assert set(x) == set(y) and "x" in x and "hist_feasible_ratio" in x
    for k in x:
        np.testing.assert_array_equal(x[k], y[k], err_msg=f"{a} vs {b}: {k}")


def test_sweep_was_sharded_and_padded(child):
    seen, arrays = child
    # the sharded sweep (the chunked one): 6 runs over 4 devices, padded to 8
    assert {"mesh_devices": 4, "padded": 8} in seen
    # the padding runs are dropped: every array has the 6 runs asked for
    assert all(v.shape[0] == 6 for v in arrays.values())


@pytest.mark.parametrize("one,other", [("one", "resumed"), ("uav_one", "uav_resumed")])
def test_identical_to_one_scan(child, one, other):
    _, arrays = child
    _assert_identical(arrays, one, other)
    # the runs differ from each other: the comparison is not of six copies of one run
    x = _side(arrays, one)["x"]
    assert not np.allclose(x[0], x[1])
