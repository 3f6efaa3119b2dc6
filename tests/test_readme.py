"""The README runs as written: each ```sh block of it runs in bash, in a scratch copy of the clone, with
every ``marv ...`` command shortened by the explicit rules below; and every repository path it names exists.

Run as a script (``python tests/test_readme.py ARGS...``) this file is the README's ``marv``: it applies the rules
to one command and runs the real ``marv`` (``tests.support.marv_command()``) with the result.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

if __name__ == "__main__":   # run by the README's shell as its `marv`: import the suite's helpers from the repository
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pytest  # noqa: E402
import yaml  # noqa: E402

from tests.support import REPO, marv_command  # noqa: E402

README = REPO / "README.md"
COPIED = ("missions", "params", "examples")   # small inputs a command might write beside: copied into the scratch clone
LINKED = ("data",)                            # large read-only inputs: linked
SITL_SECONDS = "20"                           # simulated seconds a README sitl run is cut to
SYSID_EVALS = "5"                             # evaluations a README fit is cut to


# --- the rules: how each README command is shortened (a subcommand without a rule fails the test) -----------------

def _set(args: list[str], option: str, *values: str) -> list[str]:
    """``args`` with ``option`` given exactly once, with ``values`` (replacing the README's own, if any)."""
    out, i = [], 0
    n = len(values)
    while i < len(args):
        if args[i] == option:
            i += 1 + n
            continue
        if args[i].startswith(option + "="):
            i += 1
            continue
        out.append(args[i])
        i += 1
    return out + [option, *values]


def _sitl(args: list[str]) -> list[str]:
    """Lockstep, 20 simulated seconds, no MAVLink (nothing to bind, nothing to collide with on a shared machine);
    without ``--until-done``, whose exit status says the mission was not completed, as it cannot be in 20 s."""
    args = [a for a in args if a != "--until-done"]
    args = _set(_set(args, "--speedup", "0"), "--duration", SITL_SECONDS)
    return _set(args, "--mavlink", "none")


def _sysid(args: list[str]) -> list[str]:
    """Five evaluations, no progress bar; the same logs, options and outputs."""
    return _set(_set(args, "--max-evals", SYSID_EVALS), "--no-progress")


def _campaign(args: list[str]) -> list[str]:
    """The spec cut to one run (its first mission, law, sea state and grid values; one seed, 20 s simulated), written
    beside the original so its relative paths hold; one worker."""
    spec = Path(args[0])
    data = yaml.safe_load(spec.read_text())
    for key in ("missions", "guidance", "models"):
        if isinstance(data.get(key), list):
            data[key] = data[key][:1]
    if isinstance(data.get("sea_states"), dict):
        first = next(iter(data["sea_states"]))
        data["sea_states"] = {first: data["sea_states"][first]}
    data["params"] = {k: v[0] if isinstance(v, list) else v for k, v in (data.get("params") or {}).items()}
    data.update(seeds=1, duration_s=int(SITL_SECONDS), time_limit_s=120)
    small = spec.with_name(f"readme-small-{spec.name}")
    small.write_text(yaml.safe_dump(data, sort_keys=False))
    return _set([str(small), *args[1:]], "--workers", "1")


def _as_written(args: list[str]) -> list[str]:
    """Quick enough as it is."""
    return args


RULES: dict[str, Callable[[list[str]], list[str]]] = {
    "sitl": _sitl,
    "sysid": _sysid,
    "campaign": _campaign,
    "replay": _as_written,
    "estimate": _as_written,
    "plot": _as_written,
    "mission": _as_written,
    "params": _as_written,
}


def shortened(args: list[str]) -> list[str]:
    """The arguments of one README ``marv`` command as the test runs them."""
    if not args or args[0] not in RULES:
        raise SystemExit(f"test_readme: no rule to shorten `marv {' '.join(args)}`: add one to RULES")
    return [args[0], *RULES[args[0]](args[1:])]


def main(argv: list[str]) -> int:
    """The README's ``marv``: shorten the command, say what runs, run it."""
    args = shortened(argv)
    print(f"+ marv {shlex.join(args)}", file=sys.stderr, flush=True)
    return subprocess.run([*marv_command(), *args]).returncode


# --- reading the README ---------------------------------------------------------------------------------------------

def sh_blocks(text: str) -> list[str]:
    """The ```sh code blocks of a Markdown text."""
    return re.findall(r"^```sh\n(.*?)^```", text, flags=re.S | re.M)


def logical_lines(block: str) -> list[str]:
    """The block's lines with backslash continuations joined."""
    return block.replace("\\\n", " ").splitlines()


def first_word(line: str) -> str:
    words = line.split()
    return words[0] if words else ""


def make_targets() -> set[str]:
    return set(re.findall(r"^([A-Za-z_][\w-]*):", (REPO / "Makefile").read_text(), flags=re.M))


def script(block: str) -> tuple[str, int]:
    """The block as a bash script whose ``marv`` lines are numbered calls of ``marv_readme K``, and how many there are.

    What a line may be: a ``marv`` command (run, shortened); a ``make TARGET`` line (its target must exist; not run:
    ``make test`` is this suite and ``make sitl`` is ``marv sitl``); a comment, blank, ``VAR=value`` or a ``for``
    loop's own lines. Anything else fails the test, so that nothing in a block goes unchecked."""
    lines, count, targets = [], 0, make_targets()
    for line in logical_lines(block):
        word, body = first_word(line), line.strip()
        if word == "marv":
            lines.append(line.replace("marv ", f"marv_readme {count} ", 1))
            count += 1
        elif word == "make":
            target = body.split()[1] if len(body.split()) > 1 else ""
            assert target in targets, f"README: `{body}`: no target {target!r} in the Makefile"
            lines.append(":   # " + body)
        elif not body or body.startswith("#") or re.match(r"^[A-Za-z_]\w*=\S+$", body) \
                or re.match(r"^for \w+ in .*; do$", body) or body == "done":
            lines.append(line)
        else:
            pytest.fail(f"README: `{body}`: the README test has no rule for this line")
    return "\n".join(lines) + "\n", count


# --- the tests ------------------------------------------------------------------------------------------------------

BLOCKS = sh_blocks(README.read_text())


def test_every_readme_command_has_a_rule() -> None:
    commands = [line.split() for b in BLOCKS for line in logical_lines(b) if first_word(line) == "marv"]
    assert commands, "the README shows no marv command"
    unknown = [" ".join(c) for c in commands if len(c) < 2 or c[1] not in RULES]
    assert not unknown, f"no rule to shorten: {unknown}"


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize("number", range(len(BLOCKS)), ids=lambda n: f"block{n + 1}")
def test_readme_block_runs(number: int, tmp_path: Path) -> None:
    clone = tmp_path / "clone"
    clone.mkdir()
    for name in COPIED:
        shutil.copytree(REPO / name, clone / name)
    for name in LINKED:
        (clone / name).symlink_to(REPO / name, target_is_directory=True)
    text, count = script(BLOCKS[number])
    calls = tmp_path / "calls"
    prologue = (f'set -euo pipefail\nmarv_readme() {{ echo "$1" >> {shlex.quote(str(calls))}; shift; '
                f'{shlex.quote(sys.executable)} {shlex.quote(str(Path(__file__).resolve()))} "$@"; }}\n')
    env = {k: v for k, v in os.environ.items() if not k.startswith("MARV")}
    proc = subprocess.run(["bash", "-c", prologue + text], cwd=clone, env=env, capture_output=True, text=True,
                          timeout=880)
    assert proc.returncode == 0, f"README block {number + 1} failed:\n{text}\n{proc.stderr[-4000:]}"
    ran = {int(k) for k in calls.read_text().split()} if calls.exists() else set()
    assert ran == set(range(count)), f"README block {number + 1}: commands {sorted(set(range(count)) - ran)} not run"


def _named_paths(text: str) -> set[str]:
    """Repository paths the README names: relative link targets, and words in inline code (and bench scripts)
    that begin with one of the repository's top-level folders; placeholders (``<date>``, ``*``, ``$S``) excluded."""
    prose = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)
    links = {t for t in re.findall(r"\]\(([^)\s]+)\)", prose) if not re.match(r"^(https?:|mailto:|#)", t)}
    rooms = {p.name for p in REPO.iterdir() if p.is_dir() and not p.name.startswith(".")}
    words = {w.strip(".,;:()[]") for span in re.findall(r"`([^`]+)`", prose) for w in span.split()}
    named = {w for w in words if w.split("/")[0] in rooms and "/" in w and not re.search(r"[<>*$]", w)}
    benches = {f"benchmarks/{w}" for w in words if re.fullmatch(r"bench_\w+\.py", w)}
    return links | named | benches


def test_every_path_the_readme_names_exists() -> None:
    named = _named_paths(README.read_text())
    assert "missions/thesis_course.plan" in named   # the reader finds the paths it should
    missing = sorted(p for p in named if not (REPO / p.split("#")[0]).exists())
    assert not missing, f"README names paths that do not exist: {missing}"


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
