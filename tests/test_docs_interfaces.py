"""docs/interfaces.md says what the code is: every name it gives imports, every signature it writes out is
the code's, every path it names exists."""

from __future__ import annotations

import importlib
import inspect
import re

import pytest

from tests.support import REPO

PAGE = REPO / "docs" / "interfaces.md"
PACKAGES = ("marv_autopilot", "mavlink", "canbridge", "sitl")
CODE = re.compile(r"`([^`]+)`")
NAME = re.compile(r"^((?:%s)(?:\.\w+)*)(?:\((.*)\))?$" % "|".join(PACKAGES))


def spans() -> list[str]:
    return CODE.findall(PAGE.read_text().replace("\n  ", " "))


def resolve(dotted: str) -> object:
    """The module, class, function or attribute ``dotted`` names; ImportError/AttributeError if none."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            target = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for attr in parts[i:]:
            target = getattr(target, attr)
        return target
    raise ImportError(dotted)


NAMES = sorted({s for s in spans() if NAME.match(s)})
PATHS = sorted({s for s in spans() if "/" in s and re.match(r"^[\w./-]+(\.py|\.md|\.dbc|/)$", s)})


def test_the_page_names_the_code_and_its_files():
    assert len(NAMES) > 50 and len(PATHS) > 10


@pytest.mark.parametrize("span", NAMES)
def test_every_name_on_the_page_imports_and_every_signature_is_the_codes(span):
    dotted, args = NAME.match(span).groups()
    target = resolve(dotted)
    if args is None:
        return
    written = [a.split("=")[0].split(":")[0].strip() for a in args.split(",") if a.strip() not in ("", "*")]
    real = [p.name for p in inspect.signature(target).parameters.values() if p.name != "self"]
    assert written == real, f"{dotted}: the page says ({', '.join(written)}), the code has ({', '.join(real)})"


@pytest.mark.parametrize("path", PATHS)
def test_every_path_on_the_page_exists(path):
    assert (REPO / path).exists(), path
