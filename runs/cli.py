"""``morphoplast <command> key=value ...``: every command is a Hydra config plus overrides.

The config of command ``X`` is ``conf/X.yaml`` (with its defaults list); arguments are
ordinary Hydra overrides (``task=acrobot``, ``seeds=[1,2,3]``, ``+extra=1``). A bad
override, an unknown key or a missing required value stops the command before any work
with one line naming the problem, and exit status 2.
"""

from __future__ import annotations

import gc
import importlib
import os
import sys

from omegaconf import DictConfig, ListConfig, OmegaConf

from .errors import UsageError

# `${range:42,62}` in a config: the seeds 42..61 without typing them out.
OmegaConf.register_new_resolver(
    "range", lambda a, b: ListConfig(list(range(int(a), int(b)))), replace=True
)

# command -> (module under morphoplast.runs, function taking the composed config)
COMMANDS = {
    "develop": ("develop", "develop_command", "grow genomes into networks (JSONL)"),
    "show": ("develop", "show_command", "draw a genome's development (PNG)"),
    "evaluate": ("evaluate", "evaluate_command", "evaluate genomes on a task (JSONL)"),
    "campaign": ("campaign", "campaign_command", "run a GA campaign (conditions x seeds)"),
    "compare": ("compare", "compare_command", "compare a campaign's conditions (report)"),
    "compare_encodings": (
        "compare_encodings",
        "compare_encodings_command",
        "compare campaigns of different encodings (report)",
    ),
    "pool": ("pool", "pool_command", "sample, develop and stratify a network pool"),
    "sweep": ("sweep", "sweep_command", "evaluate a pool over a plasticity grid"),
    "analyze": ("analyze", "analyze_command", "statistics and figures of a sweep"),
    "reproduce": ("reproduce", "reproduce_command", "the paper's whole programme and report"),
    "compile": ("compile", "compile_command", "build the commands' kernels ahead of time"),
}


def compose(command: str, overrides: list[str]) -> DictConfig:
    """The composed config of ``command`` with ``overrides`` applied, fully resolved."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    try:
        with initialize_config_module(config_module="morphoplast.conf", version_base="1.3"):
            cfg = hydra_compose(config_name=command, overrides=overrides)
        missing = sorted(OmegaConf.missing_keys(cfg))
        if missing:
            raise UsageError(
                "missing required option(s): " + ", ".join(f"{k}=..." for k in missing)
            )
        OmegaConf.resolve(cfg)
    except (HydraException, OmegaConfBaseException) as exc:
        message = str(exc).strip().splitlines()[0]
        raise UsageError(message) from None
    return cfg


def usage() -> str:
    lines = ["usage: morphoplast <command> [key=value ...]", "", "commands:"]
    lines += [f"  {name:<10} {help_}" for name, (_, _, help_) in COMMANDS.items()]
    lines += ["", "Show a command's options: morphoplast <command> --cfg"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(usage())
        return 0
    command, overrides = argv[0], argv[1:]
    if command not in COMMANDS:
        print(f"morphoplast: unknown command {command!r}\n\n{usage()}", file=sys.stderr)
        return 2
    show_config = "--cfg" in overrides
    overrides = [o for o in overrides if o != "--cfg"]
    try:
        cfg = compose(command, overrides) if not show_config else None
        if show_config:
            from hydra import compose as hydra_compose
            from hydra import initialize_config_module

            with initialize_config_module(config_module="morphoplast.conf", version_base="1.3"):
                print(OmegaConf.to_yaml(hydra_compose(config_name=command, overrides=overrides)))
            return 0
        from .progress import progress_interval

        progress_interval()  # a bad MORPHOPLAST_PROGRESS_INTERVAL fails before any work
        module, function, _ = COMMANDS[command]
        run = getattr(importlib.import_module(f"morphoplast.runs.{module}"), function)
        if not gc.isenabled():  # turned off by `entry` for the imports
            gc.freeze()  # what they built lives to the end: later collections skip it
            gc.enable()
        return int(run(cfg) or 0)
    except UsageError as exc:
        print(f"morphoplast {command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("morphoplast: interrupted; finished work is kept, rerun to resume", file=sys.stderr)
        return 130


def entry() -> None:
    """The ``morphoplast`` command: ``main`` with the cyclic garbage collector kept out of
    the start-up and the exit. The imports build some 140,000 objects and no garbage, and
    the interpreter's shutdown collects them all again (each pass traversing every one):
    together about a quarter of a short command's time (1.4 s of a one-genome
    ``develop``). Objects alive when the command's work starts, or when it returns, are
    frozen (``gc.freeze``): no later collection scans them; the work itself runs with
    the collector on as usual. Output into a pipe closed early (``morphoplast ... | head``)
    ends the command quietly, as other command-line tools do."""
    gc.disable()
    try:
        code = main()
        sys.stdout.flush()
    except BrokenPipeError:
        # the reader is gone: point stdout at devnull so the interpreter's own flush at
        # exit does not raise again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        code = 1
    gc.freeze()
    sys.exit(code)


if __name__ == "__main__":
    entry()
