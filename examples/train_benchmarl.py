"""Train MAPPO (or IPPO) on swarmtopo's star task with BenchMARL, through SwarmTask.

    .venv-benchmarl/bin/python examples/train_benchmarl.py [--robots 6] [--iterations 10] [--ippo]

Needs the benchmarl venv (``bash scripts/setup_integrations.sh benchmarl``). BenchMARL writes
its run folder under ``--out`` (default: a temporary folder). The script's name is not
``benchmarl.py`` on purpose: a script's folder comes first on ``sys.path``.
"""

import argparse
import tempfile

from integrations import benchmarl as adapter


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=6)
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--frames", type=int, default=600, help="env steps per iteration")
    parser.add_argument("--ippo", action="store_true")
    parser.add_argument("--out", default=None, help="BenchMARL's save folder")
    args = parser.parse_args()

    out = args.out or tempfile.mkdtemp(prefix="benchmarl-swarmtopo-")
    experiment, recorder = adapter.make_experiment(
        "ippo" if args.ippo else "mappo",
        n_robots=args.robots,
        max_steps=50,
        iterations=args.iterations,
        frames_per_batch=args.frames,
        save_folder=out,
    )
    experiment.run()
    for i, (frames, illegal, losses) in enumerate(
        zip(recorder.frames, recorder.illegal_env, recorder.losses, strict=True)
    ):
        terms = "  ".join(f"{k} {v:+.4f}" for k, v in sorted(losses.items()))
        print(f"iter {i}: frames {frames}  illegal {illegal}  {terms}")
    print(f"mean return {experiment.mean_return:+.4f}; run folder {experiment.folder_name}")


if __name__ == "__main__":
    main()
