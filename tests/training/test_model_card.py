"""Model cards (training/model_card.py): one ``NAME.md`` per model whose first ```json block is
the machine record; the loader reads a format-1 model's record from it (an old ``_meta.json``
where there is no card), and ``training.train`` writes one per run."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarm_env.topology_v2 import parallel_env
from training.config import ConfigError, load_config
from training.model_card import (
    CARD_FORMAT,
    NOT_EVALUATED,
    SIDE_FILES,
    CardError,
    benchmark_command,
    card_from_side_files,
    card_path,
    read_card,
    read_sections,
    record_from_side_files,
    write_card,
)
from training.policy import PPOPolicy, model_record

MODELS = Path(__file__).resolve().parents[2] / "models"
SHIPPED = sorted(p.stem for p in MODELS.glob("*.zip"))


def _paths(x: Any, prefix: str = "") -> dict[str, Any]:
    """Every key path of a JSON value (``a/b/0``) with its leaf value."""
    if isinstance(x, dict):
        out = {f"{prefix}/{k}": None for k in x} if x else {prefix: {}}
        for k, v in x.items():
            out |= _paths(v, f"{prefix}/{k}")
        return out
    if isinstance(x, list):
        out = {prefix: []} if not x else {}
        for i, v in enumerate(x):
            out |= _paths(v, f"{prefix}/{i}")
        return out
    return {prefix: x}


def _old_side_files(name: str, dest: Path, extra: bool = False) -> Path:
    """Copy ``models/NAME.zip`` to ``dest`` with the side files its card was made from
    (``extra``: plus a key no reader knows in each, to show nothing is dropped by name)."""
    card = read_card(MODELS / f"{name}.md")
    zp = Path(shutil.copy(MODELS / f"{name}.zip", dest / f"{name}.zip"))
    files = {
        "config": card["config"],
        "meta": card["meta"] | {"model_record": card["model_record"]},
        **{k: card[k] for k in ("summary", "imitation", "first_leg") if k in card},
    }
    for key, data in files.items():
        if extra:
            data = data | {f"unknown_{key}": {"nested": [1, None, "x"]}}
        (dest / f"{name}{SIDE_FILES[key]}").write_text(json.dumps(data, indent=2))
    return zp


# ---------------------------------------------------------------------- the format
def test_a_card_round_trips_its_record_and_sections(tmp_path):
    record = {
        "card_format": CARD_FORMAT,
        "model": "x.zip",
        "model_record": {"env": {"world_options": {}, "r_sense": 1.5}, "policy": None},
        "text": "λ2 → max, a line\n```\nthat looks like a fence, and ```json too",
        "numbers": [0, -1.25, 1e-9, 10_506_240],
        "flags": [True, False, None],
    }
    sections = {"Loading": "last in the order", "Task": "first\n\nof two paragraphs",
                "Extra": "after the known ones"}  # fmt: skip
    p = write_card(tmp_path / "x.md", record, sections)
    assert read_card(p) == record
    assert list(read_sections(p)) == ["Task", "Loading", "Extra"]
    assert read_sections(p) == sections
    # Only the first block is the record: a later ```json block in the prose is not read.
    p.write_text(p.read_text() + '\n```json\n{"model": "other"}\n```\n')
    assert read_card(p) == record


def test_a_malformed_card_is_refused_naming_the_file(tmp_path):
    missing = tmp_path / "gone.md"
    with pytest.raises(FileNotFoundError, match=re.escape(repr(str(missing)))):
        read_card(missing)
    cases = {
        "noblock.md": ("# card\n\n```python\n{}\n```\n", "has no ```json block"),
        "bad.md": ('# card\n\nintro\n\n```json\n{\n  "a": 1,\n}\n```\n', "malformed JSON.*line 8"),
        "list.md": ("```json\n[1, 2]\n```\n", "must be a JSON object, got list"),
        "open.md": ('```json\n{"a": 1}\n', "has no ```json block"),  # never closed
    }
    for name, (text, why) in cases.items():
        p = tmp_path / name
        p.write_text(text)
        with pytest.raises(CardError, match=re.escape(repr(str(p))) + ".*" + why):
            read_card(p)
    with pytest.raises(TypeError, match="must be a mapping"):
        write_card(tmp_path / "y.md", [1], {})
    with pytest.raises(ValueError, match="one non-empty line"):
        write_card(tmp_path / "y.md", {}, {"two\nlines": "x"})


# ---------------------------------------------------------------------- conversion
@pytest.mark.parametrize("name", ["star", "coverage_bc", "line"])
def test_converting_a_side_file_set_loses_no_key(tmp_path, name):
    # star has first_leg, coverage_bc imitation and no summary, line the plain set.
    zp = _old_side_files(name, tmp_path, extra=True)
    record = record_from_side_files(zp)
    assert record["card_format"] == CARD_FORMAT and record["model"] == f"{name}.zip"
    for key, suffix in SIDE_FILES.items():
        side = tmp_path / f"{name}{suffix}"
        if not side.exists():
            assert key not in record
            continue
        data = json.loads(side.read_text())
        got = record[key]
        if key == "meta":  # the loader's entry is lifted to the top level, nothing else moves
            assert "model_record" not in got
            got = got | {"model_record": record["model_record"]}
        assert _paths(got) == _paths(data), key  # every key path and every leaf value
        assert got["unknown_" + key] == {"nested": [1, None, "x"]}
    # Written and read back, the card holds the same; its sections are the defaults plus ours.
    rec, sections = card_from_side_files(zp, {"Task": "given"}, model=f"models/{name}.zip")
    assert rec == record and sections["Task"] == "given"
    assert sections["Held-out results"].startswith(NOT_EVALUATED)
    assert benchmark_command(rec, f"models/{name}.zip") in sections["Held-out results"]
    assert read_card(write_card(tmp_path / f"{name}.md", rec, sections)) == record


def test_conversion_needs_the_meta_and_config_side_files(tmp_path):
    zp = _old_side_files("line", tmp_path)
    (tmp_path / "line_config.json").unlink()
    with pytest.raises(FileNotFoundError, match="line_config.json"):
        record_from_side_files(zp)
    zp = _old_side_files("line", tmp_path)
    (tmp_path / "line_meta.json").write_text(json.dumps({"git": {}}))
    with pytest.raises(ValueError, match='line_meta.json.*has no "model_record"'):
        record_from_side_files(zp)


# ---------------------------------------------------------------------- the shipped models
def _observations(record: dict, seeds=(10_000, 10_001, 10_002)) -> list[dict]:
    env = record["env"]
    keep = ("degree_encoding", "r_sense", "objective", "target", "n_robots")
    e = parallel_env(**{k: env[k] for k in keep})
    return [e.reset(seed=s)[0] for s in seeds]


def test_every_shipped_model_is_a_zip_its_card_and_its_curves():
    assert len(SHIPPED) == 11  # eight of env v1; star_mixed, star_mixed_bc, coverage_floor_bc
    left = sorted(p.name for p in MODELS.iterdir() if p.suffix == ".json")
    assert left == []  # the side files are gone: the cards replace them
    for name in SHIPPED:
        assert card_path(MODELS / f"{name}.zip") == MODELS / f"{name}.md"
        card = read_card(MODELS / f"{name}.md")
        assert card["card_format"] == CARD_FORMAT and card["model"] == f"{name}.zip"
        assert {"model_record", "config", "meta"} <= set(card)
        text = (MODELS / f"{name}.md").read_text()
        assert f"ppo:models/{name}.zip" in text
        for png in MODELS.glob(f"{name}_learning_curve*.png"):
            assert f"]({png.name})" in text, (name, png.name)


@pytest.mark.parametrize("name", SHIPPED)
def test_a_shipped_card_loads_its_model_as_the_old_side_file_did(tmp_path, name):
    card = read_card(MODELS / f"{name}.md")
    record = model_record(MODELS / f"{name}.zip")
    assert record == card["model_record"]  # read from the card (format-1 zips)
    # The same zip beside an old-style NAME_meta.json (and no card) gives the same record and
    # the same actions; and the safe load acts as the unpickled model does.
    old = _old_side_files(name, tmp_path)
    assert not card_path(old).exists()
    assert model_record(old) == record
    new, via_meta = PPOPolicy.load(MODELS / f"{name}.zip"), PPOPolicy.load(old)
    unsafe = PPOPolicy.load(MODELS / f"{name}.zip", trust_pickles=True)
    for obs in _observations(record):
        a = new.act(obs)
        assert a == via_meta.act(obs) == unsafe.act(obs)
        assert len(set(a.values())) >= 1 and len(a) == record["env"]["n_robots"]


@pytest.mark.parametrize("name", SHIPPED)
def test_a_shipped_cards_benchmark_command_names_the_env_it_runs_in(name):
    # Its --env flags (parsed as the benchmark parses them) give an env the model accepts;
    # the default env of its task, without them, is refused where the model set an option.
    from evaluation.benchmark import _parse_env_option

    text = read_sections(MODELS / f"{name}.md")["Held-out results"]
    card = read_card(MODELS / f"{name}.md")
    cmd = benchmark_command(card, f"models/{name}.zip")
    assert cmd in text and "--seeds 50 --seed-base 10000" in cmd
    flags = dict(_parse_env_option(f) for f in re.findall(r"--env '([^']*)'", cmd))
    env = card["model_record"]["env"]
    task = {"objective": env["objective"], "target": env["target"]}
    PPOPolicy.load(MODELS / f"{name}.zip", env=parallel_env(**task, **flags))
    if flags:
        with pytest.raises(ValueError, match=f"trained with {next(iter(flags))} = "):
            PPOPolicy.load(MODELS / f"{name}.zip", env=parallel_env(**task))


def test_a_mismatched_env_is_still_refused_naming_the_option():
    with pytest.raises(ValueError) as e:
        PPOPolicy.load(MODELS / "star.zip", env=parallel_env(degree_encoding="linear"))
    msg = str(e.value)
    assert "degree_encoding = 'relative' (episode: 'linear')" in msg
    assert "--env 'degree_encoding=\"relative\"'" in msg
    with pytest.raises(ValueError, match="r_sense = 1.5 \\(episode: 0.75\\)"):
        PPOPolicy.load(MODELS / "coverage.zip", env=parallel_env(objective="coverage"))


def test_a_model_with_only_an_old_meta_json_still_loads(tmp_path):
    old = _old_side_files("coverage_cost", tmp_path)
    for suffix in ("_config.json", "_summary.json"):  # runs before cards: only _meta.json counts
        (tmp_path / f"coverage_cost{suffix}").unlink()
    policy = PPOPolicy.load(old, env=parallel_env(objective="coverage", r_sense=1.5))
    assert policy.record == read_card(MODELS / "coverage_cost.md")["model_record"]
    # Where both exist the card is read: a card contradicting the zip is refused, naming it.
    card = tmp_path / "coverage_cost.md"
    rec = read_card(MODELS / "coverage_cost.md")
    rec["model_record"]["env"]["r_sense"] = 0.75  # the zip records 1.5
    write_card(card, rec, {})
    with pytest.raises(ValueError, match=re.escape(repr(str(card))) + r" contradicts.*r_sense"):
        model_record(old)
    card.write_text("# no record here\n")
    with pytest.raises(ValueError, match=re.escape(repr(str(card))) + ' has no "model_record"'):
        model_record(old)
    card.unlink()
    assert model_record(old) == policy.record


def test_a_card_is_a_config_for_the_trainer(tmp_path):
    for name in SHIPPED:
        card = read_card(MODELS / f"{name}.md")
        got = load_config(MODELS / f"{name}.md")
        assert got == load_config(data=card["config"])
        # A mixed-N model's record names its largest training size (its config: the sizes).
        assert max(got.trained_sizes) == card["model_record"]["env"]["n_robots"]
    bare = tmp_path / "bare.md"
    write_card(bare, {"model_record": {}}, {})
    with pytest.raises(ConfigError, match=re.escape(repr(str(bare))) + ' has no "config"'):
        load_config(bare)
    bare.write_text("no block")
    with pytest.raises(ConfigError, match=re.escape(repr(str(bare))) + " has no ```json"):
        load_config(bare)


# ---------------------------------------------------------------------- training writes one
def test_a_training_run_writes_its_card_beside_its_files(tmp_path):
    from training import train as train_mod

    data = {
        "seed": 0,
        "timesteps": 1000,
        "env": {"n_robots": 5, "max_steps": 20, "degree_encoding": "relative"},
        "vec_env": {"n_copies": 2},
        "ppo": {"n_steps": 100, "batch_size": 250, "n_epochs": 1, "net_arch": [16]},
        "run": {"out": str(tmp_path), "name": "tiny", "progress_bar": False},
    }
    res = train_mod.train(load_config(data=data), argv=["--config", "tiny.toml"])
    d = res.run_dir
    for f in ("config.json", "meta.json", "summary.json", "model.zip", "learning_curve.png"):
        assert (d / f).is_file(), f  # the run keeps its files; the card is added
    card = read_card(d / "model_card.md")
    assert card["model_record"] == model_record(d / "model.zip")  # the zip's own (format 2)
    assert card["model_record"]["command"] == ["--config", "tiny.toml"]
    for key in ("config", "meta", "summary"):
        assert card[key] == json.loads((d / f"{key}.json").read_text()), key
    assert "imitation" not in card and card["summary"]["timesteps"] == res.timesteps
    sections = read_sections(d / "model_card.md")
    assert sections["Held-out results"].startswith(NOT_EVALUATED)
    cmd = benchmark_command(card, str(d / "model.zip"))
    assert cmd in sections["Held-out results"]
    assert "--env 'degree_encoding=\"relative\"'" in cmd and "--stop-at topology" in cmd
    assert "](learning_curve.png)" in sections["Learning curve"]
    assert f"{res.timesteps:,} in all" in sections["Training"]
    policy = PPOPolicy.load(d / "model.zip", env=parallel_env(degree_encoding="relative"))
    assert np.isfinite(policy.obs_dim)


def test_a_task_the_benchmark_cannot_measure_gets_a_card_saying_so():
    from training.model_card import default_sections

    card = read_card(MODELS / "line.md")
    card["model_record"]["env"]["target"] = 0.5  # a float λ2 target: no benchmark goal
    with pytest.raises(ValueError, match="target 0.5"):
        benchmark_command(card, "x.zip")
    text = default_sections(card, "x.zip")["Held-out results"]
    assert text.startswith(NOT_EVALUATED) and "(none: " in text and "target 0.5" in text
