"""Model cards: one markdown file per trained model, ``NAME.md`` beside ``NAME.zip``.

Contract
--------
* A card is human-readable markdown whose **first fenced** ```` ```json ```` **block is the
  machine record** (:func:`read_card` returns it); the prose sections after it (Task, Env,
  Training, Held-out results, Learning curve, Loading) are for people and are never parsed by
  the loader.
* The record is a JSON object::

      {"card_format": 1, "model": "NAME.zip",
       "model_record": {format, env_version, [trained_env_version], env, policy, [sizes], ...},
       "config": {the resolved training config},
       "meta": {git, argv, config_source, resumed_from, started_utc, host, versions},
       "summary": {timesteps, frames_this_run, wall_s, frames_per_s, env_share, ...},
       ["imitation": {...}], ["first_leg": {...}]}

  ``"model_record"`` is what :func:`training.policy.model_record` reads for a format-1 zip (the
  same entry the old side file ``NAME_meta.json`` held under that key); a format-2 zip records
  its own and its card's copy is documentation. The other entries are the run's side files,
  key for key: ``meta`` is ``meta.json`` without ``"model_record"``, ``summary`` is
  ``summary.json``, ``imitation`` is ``imitation.json``, ``first_leg`` the first leg's
  ``summary.json`` of a resumed run (:data:`SIDE_FILES`).
* :func:`write_card` writes a card, :func:`read_card` / :func:`read_sections` read it back
  (:func:`read_card` raises ``FileNotFoundError`` for a missing card and :class:`CardError`, a
  ``ValueError``, naming the file for one without a JSON block, with malformed JSON, or whose
  top level is not an object). :func:`card_from_side_files` builds the record and default
  sections from an old side-file set (how the shipped models were converted);
  :func:`run_card_record` builds the record of a run folder (``training.train`` writes
  ``model_card.md`` with it).

This module reads and writes JSON and text only: no torch, no SB3.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "CARD_FORMAT",
    "CardError",
    "SIDE_FILES",
    "benchmark_command",
    "card_from_side_files",
    "card_path",
    "default_sections",
    "read_card",
    "read_sections",
    "record_from_side_files",
    "run_card_record",
    "write_card",
]

#: Version of the card's JSON layout (module doc).
CARD_FORMAT = 1

#: Card key -> suffix of the old side file ``NAME<suffix>`` beside ``NAME.zip`` it replaces.
SIDE_FILES: dict[str, str] = {
    "config": "_config.json",
    "meta": "_meta.json",
    "summary": "_summary.json",
    "imitation": "_imitation.json",
    "first_leg": "_summary_first_leg.json",
}

#: The order of a card's prose sections (others given are appended after these).
SECTION_ORDER = ("Task", "Env", "Training", "Held-out results", "Learning curve", "Loading")

# The record's block: a line that is exactly ```json, up to the next line that is exactly ```.
# json.dumps(indent=2) never writes such a line (strings keep their newlines escaped, and every
# inner line is indented), so the block cannot end early.
_BLOCK = re.compile(r"^```json[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)
_SECTION = re.compile(r"^## (.+?)[ \t]*$", re.MULTILINE)

NOT_EVALUATED = "Not evaluated yet."


class CardError(ValueError):
    """A model card that cannot be read (the message names the file and the fault)."""


def card_path(model_path: str | Path) -> Path:
    """The card of a model: ``NAME.md`` beside ``NAME.zip``."""
    p = Path(model_path)
    return p.with_name(f"{p.stem}.md")


def write_card(
    path: str | Path,
    record: Mapping[str, Any],
    sections: Mapping[str, str],
    *,
    title: str | None = None,
) -> Path:
    """Write the card ``path``: a title, the JSON block of ``record``, then one ``## NAME``
    section per entry of ``sections`` (:data:`SECTION_ORDER` first). Returns the path.

    ``record`` must be a JSON object (``TypeError`` / ``ValueError`` from :mod:`json` for one
    that is not JSON-able); a section body must not itself open a ```` ```json ```` block
    before the record (it cannot: the record comes first)."""
    if not isinstance(record, Mapping):
        raise TypeError(f"a card's record must be a mapping, got {type(record).__name__}")
    p = Path(path)
    name = title or f"Model card: {record.get('model', p.stem)}"
    text = json.dumps(record, indent=2, allow_nan=False)
    ordered = [k for k in SECTION_ORDER if k in sections] + [
        k for k in sections if k not in SECTION_ORDER
    ]
    parts = [
        f"# {name}\n",
        "The JSON block below is the machine record (`training/model_card.py`); "
        "the sections after it are for people.\n",
        f"```json\n{text}\n```\n",
    ]
    for key in ordered:
        if "\n" in key or not key.strip():
            raise ValueError(f"section title {key!r} must be one non-empty line")
        parts.append(f"## {key}\n\n{sections[key].strip()}\n")
    p.write_text("\n".join(parts))
    return p


def read_card(path: str | Path) -> dict[str, Any]:
    """The machine record of the card ``path``: its first ```` ```json ```` block, parsed.

    Raises ``FileNotFoundError`` naming a missing card and :class:`CardError` naming the file
    for one without that block, with malformed JSON in it, or whose JSON is not an object."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileNotFoundError(f"model card {str(p)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as e:
        raise CardError(f"model card {str(p)!r} cannot be read: {e}") from None
    m = _BLOCK.search(text)
    if m is None:
        raise CardError(
            f"model card {str(p)!r} has no ```json block (the machine record; "
            "training/model_card.py)"
        )
    try:
        data = json.loads(m.group(1))
    except json.JSONDecodeError as e:
        line = text.count("\n", 0, m.start(1)) + e.lineno
        raise CardError(
            f"model card {str(p)!r}: malformed JSON in its record, line {line}: {e.msg}"
        ) from None
    if not isinstance(data, dict):
        raise CardError(
            f"model card {str(p)!r}: its record must be a JSON object, got {type(data).__name__}"
        )
    return data


def read_sections(path: str | Path) -> dict[str, str]:
    """``{title: body}`` of the ``## `` sections after a card's record (bodies stripped)."""
    p = Path(path)
    text = p.read_text(encoding="utf-8")
    m = _BLOCK.search(text)
    if m is None:
        raise CardError(f"model card {str(p)!r} has no ```json block")
    rest = text[m.end() :]
    heads = list(_SECTION.finditer(rest))
    return {
        h.group(1): rest[h.end() : heads[i + 1].start() if i + 1 < len(heads) else None].strip()
        for i, h in enumerate(heads)
    }


# ---------------------------------------------------------------------- building records
def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{str(path)!r}: invalid JSON: {e}") from None


def record_from_side_files(model_path: str | Path) -> dict[str, Any]:
    """The card record of ``NAME.zip`` from its old side files (:data:`SIDE_FILES`; module
    doc): every key of every side file lands in it. ``NAME_meta.json`` (with
    ``"model_record"``) and ``NAME_config.json`` are required (``FileNotFoundError`` naming the
    missing one); the others are taken where they exist."""
    p = Path(model_path)
    found = {k: p.with_name(p.stem + s) for k, s in SIDE_FILES.items()}
    for key in ("meta", "config"):
        if not found[key].is_file():
            raise FileNotFoundError(f"side file {str(found[key])!r} of {str(p)!r} does not exist")
    meta = _read_json(found["meta"])
    if not isinstance(meta, dict) or not isinstance(meta.get("model_record"), dict):
        raise ValueError(f'{str(found["meta"])!r} has no "model_record" object')
    meta = dict(meta)
    record: dict[str, Any] = {
        "card_format": CARD_FORMAT,
        "model": p.name,
        "model_record": meta.pop("model_record"),
        "config": _read_json(found["config"]),
        "meta": meta,
    }
    for key in ("summary", "imitation", "first_leg"):
        if found[key].is_file():
            record[key] = _read_json(found[key])
    return record


def run_card_record(run_dir: str | Path, model_record: Mapping[str, Any]) -> dict[str, Any]:
    """The card record of a ``training.train`` run folder's ``model.zip``: ``model_record``
    (the zip's own record) and the folder's ``config.json``, ``meta.json``, ``summary.json``
    and, with a warm start, ``imitation.json``."""
    d = Path(run_dir)
    record: dict[str, Any] = {
        "card_format": CARD_FORMAT,
        "model": "model.zip",
        "model_record": dict(model_record),
        "config": _read_json(d / "config.json"),
        "meta": _read_json(d / "meta.json"),
        "summary": _read_json(d / "summary.json"),
    }
    if (d / "imitation.json").is_file():
        record["imitation"] = _read_json(d / "imitation.json")
    return record


# ---------------------------------------------------------------------- prose
#: The tasks benchmarked by ``python -m evaluation.tasks`` rather than the topology benchmark,
#: and the protocol of each (docs/results.md).
_TASK_BENCHMARK = {
    "coverage_floor": "--params 0.1 0.2 0.3 --max-steps 200",
    "switch": "--max-steps 400",
    "lambda2_goal": "--max-steps 200",
}


def benchmark_command(record: Mapping[str, Any], model: str) -> str:
    """The held-out benchmark command for the model file ``model`` of the card ``record``:
    its task's protocol (topology targets: N = 15 30 60 120, ``--stop-at topology
    --max-steps 1000``; coverage: ``--stop-at cap --max-steps 200``; the tasks of
    ``evaluation.tasks``: its command at N = 15 30), seeds 10000-10049, and
    the ``--env`` flags of every compared option (``training.policy.match_options``; not the
    objective and target, which the benchmark sets from the model) that differs from the
    env's default."""
    from swarm_env.env.config import SwarmConfig
    from training.policy import match_options, target_kind_of_env, toml_value

    env = record["model_record"]["env"]
    default = SwarmConfig(objective=env["objective"], target=env["target"])
    flags = []
    for k, v in match_options(env).items():
        if k in ("objective", "target"):
            continue
        got = getattr(default, k)
        if (dict(got) if isinstance(got, Mapping) else got) != v:
            flags.append(f"--env '{k}={toml_value(v)}'")
    if env["objective"] in _TASK_BENCHMARK:
        protocol = _TASK_BENCHMARK[env["objective"]]
        cmd = (
            f"python -m evaluation.tasks {env['objective']} --policies ppo:{model} "
            f"--sizes 15 30 \\\n    {protocol} --seeds 50 --seed-base 10000"
        )
        return cmd + (" \\\n    " + " ".join(flags) if flags else "")
    if target_kind_of_env(env) is None:
        stop = "--stop-at cap --max-steps 200"
    else:
        stop = "--stop-at topology --max-steps 1000"
    cmd = (
        f"python -m evaluation.benchmark --policies ppo:{model} --sizes 15 30 60 120 \\\n"
        f"    --seeds 50 --seed-base 10000 {stop} --no-plots"
    )
    return cmd + (" \\\n    " + " ".join(flags) if flags else "")


def _fmt_minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f} min ({seconds:,.0f} s)"


def _command_line(argv: Sequence[str] | None) -> str:
    if not argv:
        return "(not recorded)"
    args = list(argv)
    if args[0].endswith("train.py"):
        args = ["python", "-m", "training.train", *args[1:]]
    return " ".join(a if re.fullmatch(r"[\w./:=,+-]+", a) else "'" + a + "'" for a in args)


def default_sections(
    record: Mapping[str, Any],
    model: str,
    *,
    curves: Sequence[str] = (),
) -> dict[str, str]:
    """The card sections derivable from ``record`` alone, for the model file ``model`` (the
    path the benchmark is given, e.g. ``models/star.zip``): Task (the objective and target),
    Env, Training, Held-out results (:data:`NOT_EVALUATED` and :func:`benchmark_command`),
    Learning curve (links to ``curves``, file names beside the card) and Loading."""
    rec = record["model_record"]
    env = rec["env"]
    meta = record.get("meta", {})
    summary = record.get("summary")
    trained = rec.get("trained_env_version")
    version = f"`{rec['env_version']}`" + (
        f" (trained on `{trained}`; the record was restamped)" if trained else ""
    )
    options = "\n".join(f"| `{k}` | `{json.dumps(v)}` |" for k, v in env.items())
    sizes = rec.get("sizes")
    env_text = (
        f"Env version: {version}. Every option the model was trained with "
        "(the benchmark refuses an env that differs in one it compares):\n\n"
        f"| option | value |\n|---|---|\n{options}"
        + (f"\n\nTrained at the swarm sizes {sizes}." if sizes else "")
    )
    net = rec["policy"]
    git = meta.get("git") or {}
    lines = [
        "```bash",
        _command_line(meta.get("argv")),
        "```",
        "",
        f"- git revision: `{git.get('commit')}`" + (" (dirty)" if git.get("dirty") else ""),
        f"- started: {meta.get('started_utc')}; network: `{json.dumps(net)}`",
    ]
    if meta.get("resumed_from"):
        lines.append(f"- resumed from `{meta['resumed_from']}`")
    if summary:
        lines += [
            f"- frames: {summary['timesteps']:,} in all, {summary['frames_this_run']:,} "
            f"in this run; wall time {_fmt_minutes(summary['wall_s'])}"
            + (" (interrupted)" if summary.get("interrupted") else ""),
            f"- {summary['frames_per_s']:,} frames/s, env share {summary['env_share']:.1%} "
            "of the wall time",
        ]
    host = meta.get("host") or {}
    versions = meta.get("versions") or {}
    lines.append(
        f"- machine: {host.get('cpus')} CPUs, {host.get('platform')}; "
        + ", ".join(f"{k} {v}" for k, v in versions.items())
    )
    if record.get("imitation"):
        im = record["imitation"]
        lines.append(
            f"- warm start: {im.get('frames'):,} demonstration frames of `{im.get('teacher')}`, "
            f"agreement {im.get('agreement_after', float('nan')):.1%}"
        )
    try:
        command = f"```bash\n{benchmark_command(record, model)}\n```"
    except ValueError as e:  # e.g. a float λ2 target: no benchmark target matches it
        command = f"(none: {e})"
    curve_text = (
        "\n".join(f"![{c}]({c})" for c in curves) if curves else "(no learning curve shipped)"
    )
    return {
        "Task": f"`objective = {env['objective']!r}`, `target = {env['target']!r}`.",
        "Env": env_text,
        "Training": "\n".join(lines),
        "Held-out results": f"{NOT_EVALUATED} The benchmark command (held-out seeds "
        f"10000-10049):\n\n{command}",
        "Learning curve": curve_text,
        "Loading": (
            f"`ppo:{model}` (the benchmark's and `training.policy.from_spec`'s spec) loads it "
            "without unpickling anything: the network is rebuilt from the record and "
            "`policy.pth` is read with `torch.load(weights_only=True)` (`docs/training.md`, "
            f"'Loading models safely'). `ppo-unsafe:{model}` unpickles the whole zip: "
            "trusted files only."
        ),
    }


def card_from_side_files(
    model_path: str | Path,
    sections: Mapping[str, str] | None = None,
    *,
    model: str | None = None,
) -> tuple[dict[str, Any], dict[str, str]]:
    """``(record, sections)`` of the card of ``NAME.zip`` from its old side files:
    :func:`record_from_side_files` and :func:`default_sections` (learning curves: the
    ``NAME_learning_curve*.png`` beside the zip), each section replaced by ``sections``'
    entry where one is given. ``model`` is the path the benchmark command names (default:
    ``model_path`` as given)."""
    p = Path(model_path)
    record = record_from_side_files(p)
    curves = sorted(c.name for c in p.parent.glob(f"{p.stem}_learning_curve*.png"))
    out = default_sections(record, model or str(model_path), curves=curves)
    out.update(sections or {})
    return record, out
