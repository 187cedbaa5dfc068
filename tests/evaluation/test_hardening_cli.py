"""The command-line tools refuse bad input up front and never throw finished work away.

``python -m evaluation.benchmark``: duplicates, bad counts, missing or unreadable ``ppo:``
models and an unusable ``--out`` end with exit status 2 and a message naming the fault before
any episode runs (and before anything is written); rows reach the disk as episodes finish,
so a failing or interrupted sweep keeps them. ``python -m training.train``: a bad ``--resume``
checkpoint is a config error that leaves no run folder; SIGTERM (and a SIGINT the shell had
ignored) stops training like Ctrl-C.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from evaluation import benchmark, runner
from evaluation.benchmark import PARTIAL_CSV, main, run_benchmark
from evaluation.runner import PolicyEntry

REPO = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
QUIET = ["--no-plots", "--no-progress", "--workers", "1", "--max-steps", "3"]


def rows_of(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def wait_for(cond, proc: subprocess.Popen, timeout: float, what: str) -> None:
    t_end = time.monotonic() + timeout
    while not cond():
        if proc.poll() is not None:
            raise AssertionError(f"the command ended ({proc.returncode}) before {what}")
        if time.monotonic() > t_end:
            proc.kill()
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


# ---------------------------------------------------------------------- benchmark: up front
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--policies", "star", "star", "--sizes", "5"], "duplicate policy 'star'"),
        (["--policies", "star", "--sizes", "6", "6"], "duplicate size 6"),
        (["--policies", "ppo:/missing.zip", "--sizes", "5"], "no model file at '/missing.zip'"),
        (["--policies", "ppo:", "--sizes", "5"], "'ppo:' names no model"),
    ],
)
def test_bad_policies_or_sizes_exit_2_before_anything_runs(tmp_path, capsys, args, message):
    out = tmp_path / "res"
    assert main([*args, "--seeds", "1", *QUIET, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and "Traceback" not in err
    assert not out.exists()  # nothing ran, nothing written


def test_an_unreadable_ppo_model_exits_2_naming_it(tmp_path, capsys):
    bad = tmp_path / "model.zip"
    bad.write_bytes(os.urandom(300))
    out = tmp_path / "res"
    assert main(["--policies", f"ppo:{bad}", "--sizes", "5", *QUIET, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"policy 'ppo:{bad}'" in err and "not an SB3 model zip" in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--seed-base", "-5", "argument --seed-base: must be >= 0, got -5"),
        ("--seeds", "0", "argument --seeds: must be >= 1, got 0"),
        ("--sizes", "1", "argument --sizes: must be >= 2, got 1"),
        ("--workers", "0", "argument --workers: must be >= 1, got 0"),
        ("--max-steps", "0", "argument --max-steps: must be >= 1, got 0"),
        ("--seeds", "two", "argument --seeds: expected an integer, got 'two'"),
    ],
)
def test_bad_counts_are_refused_at_parse_time(tmp_path, capsys, option, value, message):
    out = tmp_path / "res"
    argv = ["--policies", "noop", "--sizes", "5", "--seeds", "1", "--out", str(out)]
    with pytest.raises(SystemExit) as exc:
        main([*argv, option, value])
    assert exc.value.code == 2 and message in capsys.readouterr().err
    assert not out.exists()


def test_run_benchmark_refuses_a_negative_seed_base(tmp_path):
    with pytest.raises(ValueError, match="seed_base must be >= 0, got -5"):
        run_benchmark(["noop"], [5], 1, tmp_path / "res", seed_base=-5)
    assert not (tmp_path / "res").exists()


def test_an_out_that_is_not_a_directory_exits_2_naming_it(tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("keep me")
    for out, message in ((f, "is not a directory"), (f / "sub", "cannot be created")):
        assert main(["--policies", "noop", "--sizes", "5", *QUIET, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert f"output directory {str(out)!r}" in err and message in err
    assert f.read_text() == "keep me"


# ---------------------------------------------------------------------- benchmark: no loss
class _Scripted:
    """A no-op policy that raises ``exc`` when reset with ``seed``; ``on_reset`` is called on
    every reset (a probe of what is on disk at that moment)."""

    centralised = False

    def __init__(self, name, seed, exc, on_reset=None):
        self.name, self._seed, self._exc, self._on_reset = name, seed, exc, on_reset

    def reset(self, seed=None):
        if self._on_reset is not None:
            self._on_reset(seed)
        if seed == self._seed:
            raise self._exc

    def act(self, observations):
        return {a: 0 for a in observations}


def scripted(monkeypatch, exc, on_reset=None) -> None:
    """Register ``boom:SEED`` (in this process: run with one worker)."""

    def handler(arg: str) -> PolicyEntry:
        return PolicyEntry(
            lambda o: None, lambda ctx: _Scripted(f"boom:{arg}", int(arg), exc, on_reset)
        )

    monkeypatch.setitem(runner.PREFIX_HANDLERS, "boom", handler)


def test_a_failing_episode_keeps_every_other_row_and_exits_1(tmp_path, monkeypatch, capsys):
    scripted(monkeypatch, RuntimeError("boom at seed 1"))
    out = tmp_path / "res"
    argv = ["--policies", "noop", "boom:1", "--sizes", "5", "--seeds", "3", *QUIET]
    assert main([*argv, "--out", str(out)]) == 1
    rows = rows_of(out / "results.csv")
    assert [(r["policy"], r["seed"]) for r in rows] == [
        (p, str(s)) for p in ("noop", "boom:1") for s in range(3)
    ]
    assert [r["error"] for r in rows] == ["", "", "", "", "RuntimeError: boom at seed 1", ""]
    assert "1 episode(s) failed" in capsys.readouterr().err
    assert not (out / PARTIAL_CSV).exists()


def test_an_interrupted_sweep_keeps_the_finished_rows_and_exits_130(tmp_path, monkeypatch, capsys):
    # Ctrl-C while the 5th episode (boom:1 seed 1) runs: the four before it are finished.
    scripted(monkeypatch, KeyboardInterrupt())
    out = tmp_path / "res"
    argv = ["--policies", "noop", "boom:1", "--sizes", "5", "--seeds", "3", *QUIET]
    assert main([*argv, "--out", str(out)]) == benchmark.EXIT_INTERRUPTED == 130
    rows = rows_of(out / "results.csv")
    assert [(r["policy"], r["seed"]) for r in rows] == [
        ("noop", "0"), ("noop", "1"), ("noop", "2"), ("boom:1", "0")
    ]  # fmt: skip
    assert all(r["error"] == "" for r in rows)
    assert "INCOMPLETE: 4 of 6 episodes" in (out / "summary.md").read_text()
    assert "interrupted: 4 of 6 episodes finished" in capsys.readouterr().err
    assert not (out / PARTIAL_CSV).exists()


def test_rows_are_on_disk_as_soon_as_their_episode_finishes(tmp_path, monkeypatch):
    out = tmp_path / "res"
    seen: list[int] = []

    def probe(seed):  # each episode start: how many finished rows the journal holds
        seen.append(len(rows_of(out / PARTIAL_CSV)) if (out / PARTIAL_CSV).stat().st_size else 0)

    scripted(monkeypatch, RuntimeError("never"), on_reset=probe)
    res = run_benchmark(
        ["boom:-1"], [5, 6], 2, out, max_steps=3, workers=1, plots=False, progress=False
    )
    assert seen == [0, 1, 2, 3]  # no episode starts before its predecessor's row is written
    # Finish order (largest swarms first) in the journal; spec order in results.csv.
    assert [(r["n"], r["seed"]) for r in rows_of(out / "results.csv")] == [
        ("5", "0"), ("5", "1"), ("6", "0"), ("6", "1")
    ]  # fmt: skip
    assert len(res.rows) == res.episodes == 4 and not res.interrupted


@pytest.mark.parametrize(
    ("sig", "ignore_sigint", "workers"),
    [(signal.SIGINT, True, "1"), (signal.SIGTERM, False, "2")],
    ids=["sigint-ignored-at-start", "sigterm-pool"],
)
def test_a_signalled_sweep_keeps_its_rows(tmp_path, sig, ignore_sigint, workers):
    out = tmp_path / "res"
    cmd = [sys.executable, "-m", "evaluation.benchmark", "--policies", "noop", "--sizes", "5",
           "--seeds", "500", "--max-steps", "100", "--no-plots", "--no-progress",
           "--workers", workers, "--out", str(out)]  # fmt: skip

    def start() -> None:  # as a shell starts a background job of a script
        if ignore_sigint:
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    proc = subprocess.Popen(
        cmd, cwd=REPO, env=ENV, preexec_fn=start, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    partial = out / PARTIAL_CSV
    wait_for(lambda: partial.is_file() and partial.read_text().count("\n") >= 3, proc, 60, "2 rows")
    proc.send_signal(sig)
    # 500 episodes of 100 steps take minutes (> 50 s of CPU): only a stop ends it in time.
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err.decode()[-2000:]
    rows = rows_of(out / "results.csv")
    assert 2 <= len(rows) < 500 and all(r["error"] == "" for r in rows)
    assert sorted(int(r["seed"]) for r in rows) == [int(r["seed"]) for r in rows]
    assert f"interrupted: {len(rows)} of 500 episodes finished" in err.decode()
    assert not partial.exists()


# ---------------------------------------------------------------------- training
def tiny_config(out: Path, **top) -> dict:
    return {
        "seed": 0,
        "timesteps": 2000,
        "env": {"n_robots": 5, "max_steps": 20, "objective": "coverage"},
        "vec_env": {"n_copies": 2},
        "ppo": {"n_steps": 20, "batch_size": 100, "n_epochs": 1, "net_arch": [16]},
        "run": {"out": str(out), "name": "tiny", "progress_bar": False, "checkpoint_freq": 0},
        **top,
    }


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory) -> dict[str, Path]:
    """An intact model of the tiny config, and damaged copies of it."""
    from sb3_contrib import MaskablePPO

    from training.config import load_config
    from training.vec_env import SwarmVecEnv

    d = tmp_path_factory.mktemp("ckpt")
    cfg = load_config(data=tiny_config(d))
    venv = SwarmVecEnv(1, cfg.env)
    try:
        model = MaskablePPO("MlpPolicy", venv, policy_kwargs=cfg.ppo.policy_kwargs())
        model.save(d / "intact.zip")
    finally:
        venv.close()
    good = (d / "intact.zip").read_bytes()
    (d / "random.zip").write_bytes(os.urandom(len(good)))
    (d / "truncated.zip").write_bytes(good[: len(good) // 2])
    with zipfile.ZipFile(d / "intact.zip") as z:
        info = z.getinfo("policy.pth")
        start = info.header_offset + 30 + len(info.filename) + len(info.extra)
    damaged = bytearray(good)
    damaged[start + 100 : start + 140] = bytes(40)  # inside policy.pth's compressed bytes
    (d / "crc.zip").write_bytes(bytes(damaged))
    with zipfile.ZipFile(d / "intact.zip") as z, zipfile.ZipFile(d / "garbage.zip", "w") as o:
        for name in z.namelist():  # a valid zip whose policy.pth is no torch file
            o.writestr(name, os.urandom(512) if name == "policy.pth" else z.read(name))
    (d / "config.json").write_text(json.dumps(tiny_config(d)))
    return {p.stem: p for p in d.glob("*.zip")} | {"missing": d / "missing.zip", "dir": d}


@pytest.mark.parametrize(
    ("which", "message"),
    [
        ("missing", "does not exist"),
        ("random", "is not an SB3 model zip"),
        ("truncated", "is not an SB3 model zip"),
        ("crc", "member 'policy.pth' fails its CRC or decompression check"),
        ("garbage", "cannot be loaded for this config"),
    ],
)
def test_a_bad_checkpoint_is_a_config_error_that_leaves_no_run_folder(
    checkpoints, tmp_path, capsys, which, message
):
    from training import train as train_mod

    ckpt = checkpoints[which]
    out = tmp_path / "runs"
    argv = ["--config", str(checkpoints["dir"] / "config.json"), "--out", str(out)]
    assert train_mod.main([*argv, "--resume", str(ckpt)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("config error: --resume checkpoint") and repr(str(ckpt)) in err
    assert message in err and "Traceback" not in err
    assert not out.exists()


def test_an_intact_checkpoint_passes_the_check(checkpoints):
    from training.train import check_checkpoint

    check_checkpoint(checkpoints["intact"])  # the damage, not the file, fails the others


@pytest.mark.parametrize("module", ["evaluation.benchmark", "training.train"])
def test_sigterm_and_an_ignored_sigint_raise_keyboard_interrupt_in_the_block(module):
    import importlib

    stop_on_signals = importlib.import_module(module)._stop_on_signals
    old_int = signal.signal(signal.SIGINT, signal.SIG_IGN)  # as a script's background job
    old_term = signal.getsignal(signal.SIGTERM)
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            with pytest.raises(KeyboardInterrupt), stop_on_signals():
                os.kill(os.getpid(), sig)
                time.sleep(5)  # the handler runs at the next bytecode; never reached
        # Outside the block the previous dispositions are back.
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        assert signal.getsignal(signal.SIGTERM) == old_term
    finally:
        signal.signal(signal.SIGINT, old_int)


def test_sigterm_stops_training_like_ctrl_c(tmp_path):
    cfg = tmp_path / "tiny.json"
    cfg.write_text(json.dumps(tiny_config(tmp_path / "runs", timesteps=10**8)))
    proc = subprocess.Popen(
        [sys.executable, "-m", "training.train", "--config", str(cfg)],
        cwd=REPO,
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    # episodes.csv is opened when learning starts (SB3's on_training_start).
    wait_for(lambda: list((tmp_path / "runs").glob("tiny-*/episodes.csv")), proc, 60, "learn")
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err.decode()[-2000:]  # the exit status of Ctrl-C
    (run,) = (tmp_path / "runs").glob("tiny-*")
    summary = json.loads((run / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["timesteps"] < 10**8
    assert (run / "model.zip").is_file() and (run / "learning_curve.png").is_file()
    (ck,) = (run / "checkpoints").glob("model_*_steps_interrupted.zip")
    assert ck.name == f"model_{summary['timesteps']}_steps_interrupted.zip"
    assert "interrupted (SIGTERM)" in err.decode()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_signal_lost_in_a_finaliser_is_raised_at_the_next_safe_point(sig):
    # A handler that fires while Python runs a __del__ loses its exception ("Exception ignored
    # in ..."): that is how a SIGTERM once left a training run going. The record keeps it.
    from training.signals import Stop, raise_pending, stop_on_signals

    class Finaliser:
        def __del__(self):
            os.kill(os.getpid(), sig)
            for _ in range(1000):  # the handler runs at one of these bytecodes, inside __del__
                pass

    with stop_on_signals():
        f = Finaliser()
        del f  # the interrupt is raised inside __del__ and swallowed: had it escaped, the test
        # would end here with it
        with pytest.raises(KeyboardInterrupt) as e:
            raise_pending()
    assert isinstance(e.value, Stop) == (sig == signal.SIGTERM)
    raise_pending()  # leaving the block cleared the record: nothing to raise


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_inside_numba_code_is_deferred_to_the_next_safe_point(sig):
    # An exception raised in numba's cache loader left it half-built: the process then died of
    # a segfault or a double free (the CI failure of test_sigterm_stops_training_like_ctrl_c).
    # Code whose module is numba's must run to its end; the stop comes at raise_pending.
    from training.signals import Stop, raise_pending, stop_on_signals

    ns = {"__name__": "numba.core.caching_stand_in", "os": os, "sig": sig}
    exec(  # a function whose frame belongs to a numba module, as the loader's do
        "def load():\n"
        "    os.kill(os.getpid(), sig)\n"
        "    total = 0\n"
        "    for i in range(100000):\n"
        "        total += i\n"
        "    return total\n",
        ns,
    )
    with stop_on_signals():
        assert ns["load"]() == sum(range(100000))  # ran to its end: nothing raised inside
        with pytest.raises(KeyboardInterrupt) as e:
            raise_pending()
        assert isinstance(e.value, Stop) == (sig == signal.SIGTERM)
        # Outside numba code the handler still raises at once.
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), sig)
            time.sleep(5)
