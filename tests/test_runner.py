"""The runner: determinism, run independence under vmap, chunking, checkpoint and resume."""

import json
import os
import re
import subprocess
import sys

import jax
import numpy as np
import pytest

from uavjax.engine import benchmarks, registry, runner
from uavjax.engine.inputs import InputError
from uavjax.engine.runner import run_algorithm, run_keys

GENS = 12


@pytest.fixture(scope="module")
def alg():
    return registry.build("nsga3", benchmarks.constr(), 16, GENS)


@pytest.fixture(scope="module")
def sweep(alg):
    return run_algorithm(alg, GENS, runs=3, seed=7)


def test_same_seed_same_result(alg, sweep):
    again = run_algorithm(alg, GENS, runs=3, seed=7)
    np.testing.assert_array_equal(sweep.decisions, again.decisions)
    np.testing.assert_array_equal(sweep.history["ideal"], again.history["ideal"])


def test_other_seed_other_result(alg, sweep):
    other = run_algorithm(alg, GENS, runs=3, seed=8)
    assert not np.allclose(sweep.decisions, other.decisions)


def test_run_of_sweep_equals_single_run_with_its_key(alg, sweep):
    keys = run_keys(7, 3)
    single = run_algorithm(alg, GENS, runs=1, keys=keys[2:3])
    np.testing.assert_allclose(single.decisions[0], sweep.decisions[2], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(single.objectives[0], sweep.objectives[2], rtol=1e-5, atol=1e-6)


def test_prefix_of_sweep_is_a_smaller_sweep(alg, sweep):
    # run i uses fold_in(PRNGKey(seed), i): a smaller sweep is the prefix of a larger one
    two = run_algorithm(alg, GENS, runs=2, seed=7)
    np.testing.assert_allclose(two.decisions, sweep.decisions[:2], rtol=1e-5, atol=1e-6)


def test_chunks_equal_one_scan(alg, sweep):
    chunked = run_algorithm(alg, GENS, runs=3, seed=7, chunk=5)  # 5 + 5 + 2 (masked tail)
    np.testing.assert_array_equal(chunked.decisions, sweep.decisions)
    for k in sweep.history:
        np.testing.assert_array_equal(chunked.history[k], sweep.history[k])
    assert chunked.history["ideal"].shape[:2] == (3, GENS)


@pytest.mark.parametrize("reported", [False, True], ids=["chunk1", "ckpt-step1"])
def test_one_generation_calls_equal_one_scan(alg, sweep, tmp_path, reported):
    # A compiled call of one generation (chunk 1, or a checkpointed chunk of 5 reported every 2,
    # whose largest divisor within 2 is 1) must give the bits of one scan: XLA inlines a loop
    # of one trip, where the step would otherwise fuse and round differently.
    kw = (dict(chunk=5, report_every=2, progress=lambda d, t: None, checkpoint_dir=str(tmp_path))
          if reported else dict(chunk=1))
    res = run_algorithm(alg, GENS, runs=3, seed=7, **kw)
    np.testing.assert_array_equal(res.decisions, sweep.decisions)
    for k in sweep.history:
        np.testing.assert_array_equal(res.history[k], sweep.history[k])


def test_progress_called_every_generation(alg):
    # Chunks of 5 (the program of the interrupted run below): the masked generations past the
    # end of the last chunk report nothing.
    seen = []
    run_algorithm(alg, GENS, runs=3, seed=1, chunk=5, progress=lambda d, t: seen.append((d, t)))
    jax.effects_barrier()
    assert sorted(d for d, _ in seen) == list(range(1, GENS + 1))
    assert all(t == GENS and type(t) is int for _, t in seen)  # was a 0-d array


def test_interrupted_then_resumed_equals_uninterrupted(alg, sweep, tmp_path):
    class Stop(Exception):
        pass

    def boom(done, total):
        if done == 8:
            raise Stop()

    # The callback's own exception reaches the caller, and on one device it stops the sweep
    # at once: the checkpoint is the first chunk's (5 generations), not the second's.
    with pytest.raises(Stop):
        run_algorithm(alg, GENS, runs=3, seed=7, chunk=5, checkpoint_dir=str(tmp_path),
                      progress=boom)
    with np.load(tmp_path / "checkpoint.npz") as saved:
        assert json.loads(bytes(saved["meta"]).decode())["t"] == 5
    resumed = run_algorithm(alg, GENS, runs=3, seed=7, chunk=5, checkpoint_dir=str(tmp_path),
                            resume=True)
    np.testing.assert_array_equal(resumed.decisions, sweep.decisions)
    np.testing.assert_array_equal(resumed.history["feasible_ratio"], sweep.history["feasible_ratio"])


def test_step_length():
    # Without reports, a call is a chunk; with them, at most report_every generations, and with
    # checkpoints a divisor of the chunk, so that checkpoints still fall every chunk.
    assert runner._step_length(50, None, True) == 50
    assert runner._step_length(50, 10, True) == 10
    assert runner._step_length(50, 60, True) == 50
    assert runner._step_length(12, 5, False) == 5
    assert runner._step_length(12, 5, True) == 4
    assert runner._step_length(7, 3, True) == 1


class _Spy:
    """Records the host's reports and the checkpoints' generations."""

    def __init__(self, monkeypatch, stop_at=None):
        self.reports, self.saves, self.stop_at = [], [], stop_at
        real = runner._Checkpoint.save

        def save(ck, t, state, history):
            self.saves.append(t)
            real(ck, t, state, history)

        monkeypatch.setattr(runner._Checkpoint, "save", save)

    def __call__(self, done, total):
        assert type(done) is int and type(total) is int
        self.reports.append((done, total))
        if done == self.stop_at:
            raise KeyboardInterrupt


def test_host_reports_every_step_and_checkpoints_every_chunk(alg, sweep, tmp_path, monkeypatch):
    # Chunks of 6, reports every 4 at most: calls of 3 generations (a divisor of 6), the host
    # reporting after each; checkpoints after every chunk, not after every call.
    spy = _Spy(monkeypatch)
    res = run_algorithm(alg, GENS, runs=3, seed=7, chunk=6, report_every=4, progress=spy,
                        checkpoint_dir=str(tmp_path))
    assert spy.reports == [(d, GENS) for d in (0, 3, 6, 9, 12)]
    assert spy.saves == [6, 12]
    np.testing.assert_array_equal(res.decisions, sweep.decisions)
    for k in sweep.history:
        np.testing.assert_array_equal(res.history[k], sweep.history[k])


def test_interrupt_between_checkpoints_saves_the_last_generation(alg, sweep, tmp_path, monkeypatch):
    # Ctrl-C arriving at generation 9, between the checkpoints at 6 and 12: the 3 generations
    # past the last checkpoint are saved, not lost, and the resume equals the uninterrupted sweep.
    spy = _Spy(monkeypatch, stop_at=9)
    kw = dict(runs=3, seed=7, chunk=6, report_every=4, checkpoint_dir=str(tmp_path))
    with pytest.raises(KeyboardInterrupt):
        run_algorithm(alg, GENS, progress=spy, **kw)
    assert spy.saves == [6, 9]
    with np.load(tmp_path / "checkpoint.npz") as saved:
        assert json.loads(bytes(saved["meta"]).decode())["t"] == 9
    resumed = run_algorithm(alg, GENS, resume=True, **kw)
    np.testing.assert_array_equal(resumed.decisions, sweep.decisions)
    for k in sweep.history:
        np.testing.assert_array_equal(resumed.history[k], sweep.history[k])


def test_host_reports_keep_the_sweep_in_the_persistent_cache(caplog):
    # A program that calls back into Python is not kept by XLA's persistent cache, so a
    # progress bar inside the loop made every new process compile the sweep again. Two
    # algorithm objects built alike stand for two processes: the second one's sweep is read
    # from the cache with host reports, and compiled again with the in-loop callback.
    import logging

    caplog.set_level(logging.DEBUG, logger="jax._src.compiler")

    def advance_hits(**kw):
        fresh = registry.build("nsga3", benchmarks.constr(), 12, 4)  # not run elsewhere
        caplog.clear()
        run_algorithm(fresh, 4, runs=2, seed=3, progress=lambda d, t: None, **kw)
        jax.effects_barrier()
        return sum("cache hit for 'jit_advance'" in r.getMessage() for r in caplog.records)

    advance_hits(report_every=2)
    assert advance_hits(report_every=2) == 1
    advance_hits()
    assert advance_hits() == 0


_BAD = [("chunk", 0, "must be >= 1"), ("chunk", -3, "must be >= 1"),
        ("chunk", "10", "must be an integer"), ("chunk", 2.5, "must be an integer"),
        ("report_every", 0, "must be >= 1"), ("report_every", True, "must be an integer"),
        ("report_every", "10", "must be an integer"), ("report_every", 2.5, "must be an integer"),
        ("seed", 2**32, "must lie in 0..4294967295"), ("seed", -1, "must lie in"),
        ("seed", 1.5, "must be an integer"), ("seed", "0", "must be an integer"),
        ("runs", 2.5, "must be an integer"), ("runs", "2", "must be an integer"),
        ("runs", 0, "must be >= 1"), ("generations", 2.5, "must be an integer"),
        ("generations", "2", "must be an integer"), ("generations", 0, "must be >= 1"),
        ("generations", 2**30 + 1, "must be <= 1073741824"),
        ("hv_ref", [1.1], "must be 2 finite numbers"), ("hv_ref", [1, 2, 3], "must be 2 finite"),
        ("hv_ref", [1.0, float("nan")], "must be finite"), ("hv_ref", "a", "must be finite"),
        ("progress", 5, "must be callable"), ("checkpoint_dir", 5, "must be a path"),
        ("resume", "yes", "must be True or False")]


@pytest.mark.parametrize("field,bad,what", _BAD, ids=[f"{f}={b!r}" for f, b, _ in _BAD])
def test_bad_arguments_are_one_clear_error_before_anything_runs(alg, tmp_path, field, bad, what):
    # Engine callers get optimize's checks: a float or a string is refused, not truncated or
    # met by a TypeError deep in JAX; a seed outside 32 bits is refused, not aliased to
    # another; a reference point of the wrong length is refused, not broadcast. Nothing is
    # written: the checkpoint folder is made at the first save.
    ckpt = tmp_path / "ckpt"
    kw = dict(generations=GENS, runs=2, progress=lambda d, t: None, checkpoint_dir=str(ckpt))
    kw[field] = bad
    with pytest.raises(InputError, match=f"^{field}: {re.escape(what)}") as e:
        run_algorithm(alg, **kw)
    assert e.value.field == field and "\n" not in str(e.value)
    assert not ckpt.exists()


def test_numpy_integer_sizes_run_and_checkpoint_as_python_ints(alg, sweep, tmp_path):
    # NumPy integers pass the checks and become Python ints: the checkpoint's record is JSON,
    # which refused an int64 generation count at the first save.
    res = run_algorithm(alg, np.int64(GENS), runs=np.int32(3), seed=np.uint32(7),
                        chunk=np.int64(5), checkpoint_dir=str(tmp_path))
    np.testing.assert_array_equal(res.decisions, sweep.decisions)
    assert all(type(res.settings[k]) is int for k in ("generations", "runs", "seed"))
    again = run_algorithm(alg, GENS, runs=3, seed=7, chunk=5, checkpoint_dir=str(tmp_path),
                          resume=True)
    np.testing.assert_array_equal(again.decisions, sweep.decisions)


def test_hv_ref_is_checked_against_the_problem_before_tracing(alg):
    # With the problem given its length is checked at once; without, while tracing (above).
    with pytest.raises(InputError, match="^hv_ref: must be 2 finite numbers"):
        run_algorithm(alg, GENS, runs=2, hv_ref=[1.1], problem=benchmarks.constr())


def test_a_checkpoint_path_that_is_a_file_is_refused(alg, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(InputError, match="^checkpoint_dir: .* is a file, not a folder"):
        run_algorithm(alg, GENS, runs=2, checkpoint_dir=str(f))
    assert f.read_text() == "x"


@pytest.mark.parametrize("name", ["nsga2", "nsga3", "ansga3-pps-generic"])
def test_build_refuses_a_population_below_four(name):
    with pytest.raises(InputError, match="^pop_size: must be >= 4, got 3"):
        registry.build(name, benchmarks.constr(), 3, GENS)
    with pytest.raises(InputError, match="^generations: must be an integer"):
        registry.build(name, benchmarks.constr(), 8, 2.5)


def test_resume_refuses_other_settings(alg, tmp_path):
    run_algorithm(alg, GENS, runs=3, seed=1, chunk=5, checkpoint_dir=str(tmp_path))
    with pytest.raises(ValueError, match="other settings"):
        run_algorithm(alg, GENS, runs=3, seed=2, chunk=5, checkpoint_dir=str(tmp_path), resume=True)


def test_resume_refuses_other_keys_and_records_them(alg, tmp_path):
    # Explicit keys stand in for the seed: a resume with other keys ran, half one sweep and
    # half another, and the result recorded the unused default seed.
    run_algorithm(alg, GENS, runs=3, keys=run_keys(7, 3), chunk=5, checkpoint_dir=str(tmp_path))
    with pytest.raises(ValueError, match=r"differing: keys\)"):
        run_algorithm(alg, GENS, runs=3, keys=run_keys(8, 3), chunk=5,
                      checkpoint_dir=str(tmp_path), resume=True)
    done = run_algorithm(alg, GENS, runs=3, keys=run_keys(7, 3), chunk=5,
                         checkpoint_dir=str(tmp_path), resume=True)
    assert done.settings["seed"] is None and len(done.settings["keys"]) == 16


def test_resume_refuses_another_hv_reference(alg, tmp_path):
    # The HV record was not fingerprinted: a resume without it failed with KeyError 'hv', and
    # one with another reference point mixed two records.
    run_algorithm(alg, GENS, runs=3, seed=1, chunk=5, checkpoint_dir=str(tmp_path))
    with pytest.raises(ValueError, match=r"differing: hv_ref\)"):
        run_algorithm(alg, GENS, runs=3, seed=1, chunk=5, checkpoint_dir=str(tmp_path),
                      resume=True, hv_ref=[2.0, 2.0])


def test_resume_refuses_another_box_or_evaluate(tmp_path):
    import jax.numpy as jnp

    import uavjax

    def ev(x):
        return jnp.stack([x[0], 1 - jnp.sqrt(x[0]) + x[1]]), (0.2 - x[0])[None]

    def other(x):  # the same name, other code
        return jnp.stack([x[0], 1 - jnp.sqrt(x[0]) + 2 * x[1]]), (0.2 - x[0])[None]

    other.__name__ = "ev"
    kw = dict(algorithm="nsga2", pop_size=8, generations=2, runs=1, seed=1, chunk=1,
              checkpoint_dir=str(tmp_path))
    uavjax.optimize(uavjax.Problem(ev, [0, 0], [1, 1]), **kw)
    for changed in (uavjax.Problem(ev, [0, 0], [0.1, 0.1]), uavjax.Problem(other, [0, 0], [1, 1])):
        with pytest.raises(ValueError, match=r"differing: problem_fingerprint\)"):
            uavjax.optimize(changed, resume=True, **kw)
    uavjax.optimize(uavjax.Problem(ev, [0, 0], [1, 1]), resume=True, **kw)  # the same resumes


def _edit_checkpoint(path, edit):
    with np.load(path) as saved:
        arrays = {k: saved[k] for k in saved.files}
    edit(arrays)
    np.savez(path, **arrays)


@pytest.mark.parametrize("label, edit, needle", [
    ("a member dropped", lambda a: a.update(state_0=a["state_0"][:, :-1]), "state_0 is float"),
    ("float64 state", lambda a: a.update(state_0=a["state_0"].astype(np.float64)), "state_0 is float64"),
    ("an array missing", lambda a: a.update(meta=np.frombuffer(json.dumps(
        {**json.loads(bytes(a["meta"]).decode()), "n_leaves": 1}).encode(), np.uint8)), "holds 1 state arrays"),
    ("history too short", lambda a: a.update(hist_feasible_ratio=a["hist_feasible_ratio"][:, :-1]),
     "hist_feasible_ratio has shape"),
])
def test_resume_refuses_a_checkpoint_that_does_not_fit(alg, tmp_path, label, edit, needle):
    # A damaged or edited checkpoint with the right fingerprint: refused by name before the
    # compiled program sees it (it raised XLA's "Argument types differ" from inside).
    run_algorithm(alg, GENS, runs=3, seed=1, chunk=5, checkpoint_dir=str(tmp_path))
    _edit_checkpoint(tmp_path / "checkpoint.npz", edit)
    with pytest.raises(ValueError, match="does not fit this sweep") as e:
        run_algorithm(alg, GENS, runs=3, seed=1, chunk=5, checkpoint_dir=str(tmp_path), resume=True)
    assert needle in str(e.value)


def test_bad_sizes_are_clear_errors(alg):
    with pytest.raises(ValueError, match="generations"):
        run_algorithm(alg, 0, runs=2)
    with pytest.raises(ValueError, match="runs"):
        run_algorithm(alg, 3, runs=0)


def test_uav_readings_share_one_program_and_keep_their_own_g3():
    # The g3 reading is data of the compiled sweep: the literal run reuses the intended run's
    # executable, and its final population still scores as the literal model scores it.
    from uavjax import problem as uav_problem
    from uavjax import scenarios
    from uavjax.algorithms.uav import UAVProblem
    from uavjax.engine import runner
    from uavjax.paths import to_path

    scen = scenarios.get("scenario1", constraint_model="paper")
    runs, n, gens = 2, 12, 3
    results, sizes = {}, []
    for literal in (False, True):
        prob = UAVProblem(scen.replace(literal_g3=literal), reading_as_data=True)
        alg = registry.build("nsga2-pm", prob, n, gens)
        results[literal] = run_algorithm(alg, gens, runs=runs, seed=4, problem=prob,
                                         settings={"literal_g3": literal})
        sizes.append(len(runner._EXECUTABLES))
    assert sizes[1] == sizes[0]  # no second compile
    # by default the reading is code: the two readings are two programs
    keys = {UAVProblem(scen.replace(literal_g3=lit)).cache_key for lit in (False, True)}
    assert len(keys) == 2
    lit = scen.replace(literal_g3=True)
    for literal, res in results.items():
        s = scen.replace(literal_g3=literal)
        want = uav_problem.evaluate(to_path(jax.numpy.asarray(res.decisions), s), s)
        # a few float32 ulps: the sweep and this call compile the model into different fusions
        np.testing.assert_allclose(res.constraints, np.asarray(want.constraints), rtol=1e-5,
                                   atol=1e-6)
    # the two readings score the literal run's paths differently, so the check can fail
    paths = to_path(jax.numpy.asarray(results[True].decisions), lit)
    g3 = [np.asarray(uav_problem.evaluate(paths, s).constraints)[..., 2]
          for s in (scen, lit)]
    assert not np.allclose(g3[0], g3[1])


def test_sharded_and_unsharded_sweeps_of_one_configuration_share_a_process():
    # A process with two CPU devices runs one configuration unsharded, then sharded with no
    # padding (the runs a multiple of the devices), then unsharded again. The compiled sweeps
    # are kept per device layout: a sweep once reused the other layout's program and failed
    # on its input shardings. A tiny NSGA-II computes the same bits both ways.
    code = ("import jax, numpy as np\n"
            "from uavjax.engine import benchmarks, registry, runner\n"
            "assert len(jax.devices()) == 2, jax.devices()\n"
            "alg = registry.build('nsga2', benchmarks.constr(), 8, 2)\n"
            "r = [runner.run_algorithm(alg, 2, runs=2, seed=3, shard=s)\n"
            "     for s in (False, True, False)]\n"
            "assert [x.decisions.shape for x in r] == [(2, 8, 2)] * 3\n"
            "for x in r[1:]:\n"
            "    np.testing.assert_array_equal(x.decisions, r[0].decisions)\n"
            "print(len(runner._EXECUTABLES))\n")
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    env["XLA_FLAGS"] = env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-1] == "2"  # two programs, the third sweep reused the first's
