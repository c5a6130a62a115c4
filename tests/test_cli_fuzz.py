"""Every `gisd` command answers bad input with one line and exit code 2, never a traceback.

A hypothesis test draws command lines for each command in `gisd.commands.COMMANDS` from its real options
(names, choices and typed values read off its parser) mixed with garbage, and runs them in-process. So
that no example starts minutes of work, the entry point of each command's long work (training epochs,
rollouts, a sweep's runs) is replaced by one that stops the example as accepted (`LONG_WORK`):
everything before it (parsing, config checks, building environments, networks and the replay buffer,
creating folders) runs for real, and so do the first training epoch in the arena and a symmetry check
of a few arena samples. A few command lines run in a subprocess through the real entry point.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import os
import re
import shutil
import signal
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gisd import commands
from gisd.cli import build_parser, main
from gisd.envs import SPECS
from gisd.training.config import PRESETS, Config, preset
from gisd.training.trainer import Trainer

torch.set_num_threads(1)

TINY_SET = [
    "hidden=16,16",
    "learning_starts=800",
    "grad_steps=4",
    "eval_every=1",
    "eval_skills=4",
    "checkpoint_every=1",
    "partial_free_hidden=8",
]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
EXAMPLES_PER_COMMAND = int(os.environ.get("GISD_FUZZ_EXAMPLES", 120))  # more for a deeper search
EXAMPLE_TIME_LIMIT_S = 15  # an example running longer has found work that is not bounded

ERROR_LINE = re.compile(r"^gisd( [\w-]+)?: error: \S.*$")


class WorkStarts(BaseException):
    """Raised where a command's long work would begin: its arguments were accepted."""


class TooLong(BaseException):
    pass


# where each command's long work begins (module, attribute path): the first epoch's collection, the first
# rollout, the sweep's runs; everything before it runs for real
LONG_WORK = {
    # the step-0 evaluation (48 rollouts: seconds on the Quadruped), then the first epoch's collection
    "train": [
        ("gisd.training.trainer", "Trainer.begin"),
        ("gisd.training.trainer", "Trainer.collect"),
    ],
    "eval": [("gisd.evaluation.evaluate", "rollout_skills")],
    "report": [("gisd.evaluation.evaluate", "rollout_skills")],
    "downstream": [("gisd.downstream.run", "Downstream.collect")],
    "sweep": [("gisd.sweep", "run_sweep")],
    "check-symmetry": [("gisd.envs.checker", "check_symmetry")],  # run for real when small, see `bounded`
    "find-symmetry": [("gisd.envs.discovery.search", "propose")],  # after the environment is built and checked
    "baseline": [("gisd.evaluation.baselines", "rollout")],
}


def subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


COMMAND_NAMES = list(subcommands())


def test_every_registered_command_is_fuzzed():
    assert len(COMMAND_NAMES) == len(commands.COMMANDS)
    assert set(COMMAND_NAMES) <= set(LONG_WORK), (
        f"say where the long work of {set(COMMAND_NAMES) - set(LONG_WORK)} begins"
    )


# ---------------------------------------------------------------- the folders bad and good paths point at


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz")
    runs = root / "runs"
    run = runs / "arena-run"
    with contextlib.redirect_stdout(io.StringIO()):
        assert (
            main(
                [
                    "train",
                    "--env",
                    "arena",
                    "--device",
                    "cpu",
                    "--no-progress",
                    "--steps",
                    "800",
                    "--out",
                    str(run),
                    "--set",
                    *TINY_SET,
                ]
            )
            == 0
        )
    ant_run = runs / "ant-run"  # untrained (epoch 0): downstream tasks need Ant skills
    ant = preset("ant-gisd").override(
        steps=200, num_envs=1, hidden=(16, 16), partial_free_hidden=(8,), buffer_size=400, device="cpu", progress=False
    )
    with Trainer(ant, ant_run) as trainer:
        trainer.save_checkpoint(trainer.records[0])
    (root / "empty").mkdir()
    (root / "a-file").write_text("not a folder\n")
    (root / "fresh").mkdir()
    return {"root": root, "runs": runs, "run": run, "ant_run": ant_run}


def path_values(f) -> list[str]:
    root = f["root"]
    return [
        str(f["run"]),
        str(f["ant_run"]),
        str(f["runs"]),
        str(root / "empty"),
        str(root / "missing"),
        str(root / "a-file"),
        str(root / "a-file" / "below"),
        "/dev/full/run",
        "/proc/gisd-run",
        "/dev/full",
        "",
        "runs/x",
    ]


# ---------------------------------------------------------------- values drawn from the real option set

SMALL_INTS = st.integers(-3, 64).map(str)
HUGE_INTS = st.sampled_from([str(10**30), str(2**63), str(2**32), "-" + str(10**20)])
FLOATS = st.sampled_from(["0", "-1", "1e-9", "0.5", "1e30", "nan", "inf", "-inf", "1e400", "3e-4"])
GARBAGE = st.text(alphabet=st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=12)
IRREPS = st.sampled_from(["rot1", "rot2", "trivial", "flip", "trivial,flip,trivial,flip", "rot1,rot1", "bogus", ""])
DEVICES = st.sampled_from(["cpu", "auto", "cuda", "cuda:7", "tpu", "meta", ""])
ENV_NAMES = st.sampled_from([*SPECS, "gisd/Ant-v0", "CartPole-v1", "bogus"])


def mostly(valid, garbage=GARBAGE):
    """Valid values three times in four, so that most command lines get past the parser."""
    return st.one_of(valid, valid, valid, garbage)


def int_values(dest: str):
    bounded_elsewhere = dest in ("steps", "seed", "seeds")  # validated, or only the length of the (stubbed) work
    return mostly(st.one_of(SMALL_INTS, HUGE_INTS) if bounded_elsewhere else SMALL_INTS)


def set_items(config_cls):
    fields = {f.name: f for f in dataclasses.fields(config_cls)}

    def value(name):
        current = getattr(config_cls(), name)
        if isinstance(current, bool):
            return st.sampled_from(["true", "false", "yes", "0", "maybe", ""])
        if isinstance(current, tuple):
            return mostly(st.lists(st.integers(-2, 48).map(str), max_size=3).map(",".join))
        if isinstance(current, int):
            return mostly(st.one_of(SMALL_INTS, HUGE_INTS) if name == "buffer_size" else SMALL_INTS)
        if isinstance(current, float):
            return mostly(FLOATS)
        if name == "env":
            return ENV_NAMES
        return mostly(
            st.sampled_from(
                [
                    "gisd",
                    "metra",
                    "plain",
                    "partial",
                    "equivariant",
                    "mean",
                    "sum",
                    "orbit",
                    "none",
                    "preset",
                    "rot1",
                    "ant-multigoal",
                    "cpu",
                ]
            )
        )

    named = st.sampled_from(sorted(fields)).flatmap(lambda k: value(k).map(lambda v: f"{k}={v}"))
    return mostly(named, st.one_of(GARBAGE, st.sampled_from(["lr", "=3", "bogus=1", "hidden=", "seed=-1"])))


def downstream_config():
    from gisd.downstream.hierarchical import DownstreamConfig

    return DownstreamConfig


def values_for(action: argparse.Action, command: str, f):
    dest, kind = action.dest, getattr(action.type, "__name__", None)
    if action.choices:
        return mostly(st.sampled_from(list(action.choices)))
    if action.type is Path or kind == "_folder" or dest in ("out", "run", "dir"):
        return mostly(st.one_of(st.sampled_from(path_values(f)), st.just("@fresh")))
    if kind in ("int", "_positive_int", "_seed"):
        return int_values(dest)
    if kind == "float":
        return mostly(FLOATS)
    if dest == "overrides":
        return set_items(downstream_config() if command == "downstream" else Config)
    named = {
        "env": ENV_NAMES,
        "preset": st.sampled_from(list(PRESETS)),
        "irreps": IRREPS,
        "device": DEVICES,
        "levels": st.sampled_from(["100,300", "0", "-1", "a,b", "", "50"]),
        "ray": st.sampled_from(["", "bogus:1", "127.0.0.1:1"]),
    }
    return mostly(named[dest]) if dest in named else GARBAGE


@st.composite
def command_lines(draw, command: str, f) -> list[str]:
    """Half of the lines: a valid line of the command with one to three changes (a value swapped for another,
    an option added, a word dropped), which reach deep into the command; the other half drawn freely."""
    return draw(st.one_of(near_valid_lines(command, f), free_lines(command, f)))


def option_groups(line: list[str]) -> list[list[str]]:
    """["eval", RUN, "--skills", "2"] -> [["eval"], [RUN], ["--skills", "2"]]: each option with its values."""
    groups: list[list[str]] = []
    for word in line:
        if word.startswith("--") or not groups or len(groups) == 1:
            groups.append([word])
        else:
            groups[-1].append(word)
    return groups


@st.composite
def near_valid_lines(draw, command: str, f) -> list[str]:
    parser = subcommands()[command]
    optional = [a for a in parser._actions if a.option_strings and not isinstance(a, argparse._HelpAction)]
    by_flag = {flag: a for a in optional for flag in a.option_strings}
    positional = [a for a in parser._actions if not a.option_strings]
    groups = option_groups(minimal_lines(f)[command])
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["swap", "swap", "add", "add", "drop"])) if len(groups) > 1 else "add"
        if op == "add":
            a = draw(st.sampled_from(optional))
            values = (
                []
                if a.nargs == 0
                else draw(st.lists(values_for(a, command, f), min_size=1, max_size=1 if a.nargs is None else 3))
            )
            groups.append([draw(st.sampled_from(a.option_strings)), *values])
        elif op == "drop":
            del groups[draw(st.integers(1, len(groups) - 1))]
        else:
            g = groups[draw(st.integers(1, len(groups) - 1))]
            owner = by_flag.get(g[0]) or (positional[0] if positional and not g[0].startswith("--") else None)
            if owner is None or len(g) == 1 and g[0].startswith("--"):
                continue
            i = draw(st.integers(1 if g[0].startswith("--") else 0, len(g) - 1))
            g[i] = draw(values_for(owner, command, f))
    return [word for g in groups for word in g]


@st.composite
def free_lines(draw, command: str, f) -> list[str]:
    parser = subcommands()[command]
    actions = [a for a in parser._actions if not isinstance(a, argparse._HelpAction)]
    positional = [a for a in actions if not a.option_strings]
    optional = [a for a in actions if a.option_strings]
    args = [command]
    for a in positional:
        if draw(st.integers(0, 9)):
            args.append(draw(values_for(a, command, f)))
    required = [a for a in optional if a.required and draw(st.integers(0, 9))]
    chosen = required + draw(st.lists(st.sampled_from(optional), max_size=6))
    for a in chosen:
        flag = draw(st.sampled_from(a.option_strings))
        if a.nargs == 0:
            args.append(flag)
        elif a.nargs == "+":
            args += [flag, *draw(st.lists(values_for(a, command, f), min_size=1, max_size=4))]
        elif draw(st.integers(0, 19)) == 0:
            args.append(flag)  # the value left out
        else:
            args += [flag, draw(values_for(a, command, f))]
    if draw(st.integers(0, 9)) == 0:  # an option or word that no command has
        args.append(draw(st.one_of(GARBAGE, st.sampled_from(["--bogus", "-x", "--steps=", "--", "--help", "-h"]))))
    return args


# ---------------------------------------------------------------- running one command line


def concrete(args: list[str], f, serial: int) -> list[str]:
    return [str(f["root"] / "fresh" / f"out{serial}") if a == "@fresh" else a for a in args]


def run_in_process(args: list[str]) -> tuple[object, str, str]:
    out, err = io.StringIO(), io.StringIO()

    def too_long(signum, frame):
        raise TooLong

    previous = signal.signal(signal.SIGALRM, too_long)
    signal.alarm(EXAMPLE_TIME_LIMIT_S)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(args)
            except SystemExit as exc:
                code = exc.code
            except WorkStarts:
                code = "work"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return code, out.getvalue(), err.getvalue()


def check_outcome(args: list[str], code, stdout: str, stderr: str) -> None:
    shown = " ".join(repr(a) for a in args)
    assert "Traceback" not in stderr and "Traceback" not in stdout, f"{shown}\n{stderr}"
    if code == "work":
        return
    if code == 1 and args[0] == "check-symmetry":  # its documented answer "outside tolerance", a full report
        assert stdout.strip() and not stderr.strip(), f"{shown}\n{stderr}"
        return
    if code == 1 and args[0] == "train":  # the numerical guard: a diverging run (lr=1e30) stops with code 1
        assert re.fullmatch(r"gisd train: stopped: non-finite .* at env step \d+.*", stderr.strip()), (
            f"{shown}\n{stderr}"
        )
        return
    assert code in (0, 2, None), f"{shown}: exit code {code}\n{stderr}"
    if code == 2:
        lines = stderr.strip().splitlines()
        assert lines and ERROR_LINE.match(lines[-1]), f"{shown}: not a one-line error\n{stderr}"
        assert all(line.startswith("warning:") for line in lines[:-1]), f"{shown}: more than one line\n{stderr}"


@pytest.fixture
def bounded(monkeypatch):
    """Stop each command where its long work begins, except what is quick enough to run for real: the first
    training epoch in the arena, the symmetry checker on a few arena samples."""
    import importlib

    from gisd.envs import checker
    from gisd.training import trainer

    def stop(*args, **kwargs):
        raise WorkStarts

    real_collect, real_check = trainer.Trainer.collect, checker.check_symmetry
    real_start = trainer.Trainer.begin

    def arena_start(self):
        if self.cfg.env != "arena":
            raise WorkStarts
        return real_start(self)

    def first_arena_epoch(self, active):
        if any(r.epoch > 0 for r in active) or self.cfg.env != "arena":
            raise WorkStarts
        return real_collect(self, active)

    def check_if_small(env, *, samples, reset_samples, **kwargs):
        if samples > 16 or reset_samples > 16 or "Arena" not in type(env.unwrapped).__name__:
            raise WorkStarts
        return real_check(env, samples=samples, reset_samples=reset_samples, **kwargs)

    quick = {real_collect: first_arena_epoch, real_check: check_if_small, real_start: arena_start}
    for places in LONG_WORK.values():
        for module, attr in places:
            owner = importlib.import_module(module)
            *path, name = attr.split(".")
            for part in path:
                owner = getattr(owner, part)
            monkeypatch.setattr(owner, name, quick.get(getattr(owner, name), stop))


OUTCOMES: Counter = Counter()


@pytest.mark.parametrize("command", COMMAND_NAMES)
def test_random_command_lines_give_no_traceback_and_exit_0_or_2(command, folders, bounded, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # default run folders (runs/…) land here
    serial = iter(range(10**9))

    @settings(
        max_examples=EXAMPLES_PER_COMMAND,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(command_lines(command, folders))
    def fuzz(args):
        args = concrete(args, folders, next(serial))
        try:
            code, stdout, stderr = run_in_process(args)
        except TooLong:
            pytest.fail(f"{' '.join(map(repr, args))} ran past {EXAMPLE_TIME_LIMIT_S} s: bound its work in LONG_WORK")
        check_outcome(args, code, stdout, stderr)
        OUTCOMES[command, code] += 1

    fuzz()
    print(
        f"{command}: {sum(n for (c, _), n in OUTCOMES.items() if c == command)} command lines, outcomes "
        f"{ {k: n for (c, k), n in OUTCOMES.items() if c == command} }"
    )


# ---------------------------------------------------------------- a handful through the real entry point


def test_a_handful_of_command_lines_through_the_real_entry_point(folders):
    """Run side by side: real training, refused values and folders, `--debug`, and a stdout on a full disk."""
    fresh = folders["root"] / "fresh"
    tiny = ["--env", "arena", "--device", "cpu", "--no-progress", "--set", *TINY_SET]
    cases = [  # (argv, exit code, text in the output, stdout to /dev/full)
        (["train", *tiny, "--steps", "800", "--out", str(fresh / "sub-ok")], 0, "done: 800 env steps", False),
        (["train", *tiny, "lr=inf", "--out", str(fresh / "sub-inf")], 2, "expected a finite number", False),
        # not root/missing: the fuzzed command lines may have trained a run into that one
        (["eval", str(folders["root"] / "never-created")], 2, "never-created", False),
        (["--debug", "train", *tiny, "--steps", "800", "--out", "/dev/full/run"], 1, "Traceback", False),
        (
            ["check-symmetry", "--env", "arena", "--samples", "2", "--reset-samples", "0"],
            2,
            "gisd check-symmetry: error: No space left on device",
            True,
        ),
    ]
    procs = []
    with open("/dev/full", "w") as full:
        for args, *_, to_full in cases:
            procs.append(
                subprocess.Popen(
                    [sys.executable, "-m", "gisd.cli", *args],
                    stdout=full if to_full else subprocess.PIPE,
                    stderr=subprocess.PIPE,
                    text=True,
                    env=ENV,
                )
            )
        for (args, expected, text, _), proc in zip(cases, procs):
            stdout, stderr = proc.communicate(timeout=180)
            stdout = stdout or ""
            if args[0] != "--debug":
                check_outcome(args, proc.returncode, stdout, stderr)
            assert proc.returncode == expected and text in stdout + stderr, (
                f"{args}: {proc.returncode}\n{stdout}\n{stderr}"
            )


# ---------------------------------------------------------------- named bad inputs for every command


def minimal_lines(f, fresh: str = "@fresh") -> dict[str, list[str]]:
    """A valid command line of each command, small; the fuzz changes it, and its folders are swapped for bad
    ones below. `@fresh` becomes a new folder."""
    return {
        "train": ["train", "--env", "arena", "--device", "cpu", "--steps", "800", "--out", fresh, "--set", *TINY_SET],
        "eval": ["eval", str(f["run"]), "--skills", "2", "--out", fresh],
        "report": ["report", str(f["runs"])],
        "downstream": ["downstream", str(f["ant_run"]), "--task", "ant-multigoal", "--out", fresh],
        "sweep": ["sweep", "--env", "arena", "--algos", "gisd", "--seeds", "0", "--steps", "800", "--out", fresh],
        "check-symmetry": ["check-symmetry", "--env", "arena", "--samples", "2", "--reset-samples", "0"],
        "find-symmetry": ["find-symmetry", "--env", "ant", "--samples", "2"],
        "baseline": ["baseline", "--env", "arena", "--skills", "2", "--draws", "1"],
    }


def folder_slots(command: str, line: list[str]) -> list[int]:
    """Indices in `line` of the values of the command's folder arguments (positional RUN/DIR and --out)."""
    parser = subcommands()[command]
    slots = [1] if any(not a.option_strings and a.dest in ("run", "dir") for a in parser._actions) else []
    return slots + [i + 1 for i, a in enumerate(line) if a == "--out"]


@pytest.mark.parametrize("command", COMMAND_NAMES)
def test_bad_folders_unknown_options_and_values_are_one_line_errors(command, folders, bounded, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    root = folders["root"]
    line = minimal_lines(folders, fresh=str(root / "fresh" / f"minimal-{command}"))[command]
    bad_lines = [line + ["--bogus-option"], line + ["--help-me"], [command, "--env"]]
    bad_lines += [line[:i] + [line[i] + "x"] + line[i + 1 :] for i, a in enumerate(line) if a in ("arena", "gisd")]
    for slot in folder_slots(command, line):
        for bad in (
            root / "missing-folder",
            root / "a-file",
            root / "a-file" / "below",
            Path("/dev/full/run"),
            Path("/proc/gisd-run"),
        ):
            if line[slot - 1] != "--out" or bad != root / "missing-folder":  # a missing --out is created
                bad_lines.append((line[:slot] + [str(bad)] + line[slot + 1 :], str(bad)))
    for args in bad_lines:
        args, named = args if isinstance(args, tuple) else (args, "")
        code, stdout, stderr = run_in_process(args)
        check_outcome(args, code, stdout, stderr)
        assert code == 2, f"{args}: exit code {code}\n{stdout}\n{stderr}"
        assert named in stderr, f"{args}: the message does not name {named}\n{stderr}"


@pytest.mark.parametrize("command", COMMAND_NAMES)
def test_a_full_disk_is_a_one_line_error(command, folders, tmp_path, monkeypatch, request):
    """Every file a command writes (its --out folder, a report into DIR) on a filesystem with no space left.
    Evaluation runs for real (2 arena skills); the other commands stop where their long work begins."""
    monkeypatch.chdir(tmp_path)
    if command != "eval":
        request.getfixturevalue("bounded")
    disk = tmp_path / "disk"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(disk)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here (not root?)")
    try:
        shutil.copytree(folders["run"], disk / "runs" / "arena-run")
        with open(disk / "filler", "wb", buffering=0) as f:  # fill every last block
            with contextlib.suppress(OSError):
                while True:
                    f.write(b"\0" * 4096)
        line = minimal_lines(folders, fresh=str(disk / "out"))[command]
        if command == "report":
            line = ["report", str(disk / "runs")]
        code, stdout, stderr = run_in_process(line)
        check_outcome(line, code, stdout, stderr)
        if command == "sweep":  # it writes only from its runs' processes and after them, past the stub
            assert code == "work", f"{line}: {code}\n{stderr}"
        elif "--out" in line or command == "report":
            assert code == 2 and "No space left on device" in stderr, f"{line}: {code}\n{stderr}"
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)
