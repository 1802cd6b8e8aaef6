"""The house: the CLI's entry points and the README's commands that CI relies on."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

import smartdevice
from smartdevice.cli import main
from tests.import_graph import circle, package_graph

ROOT = Path(__file__).resolve().parent.parent


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return re.findall(r"```sh\n(.+?)\n```", text)


def test_version_flag_prints_the_package_version(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"smartdevice {smartdevice.__version__}"


def test_help_names_the_program():
    result = subprocess.run(
        [sys.executable, "-m", "smartdevice", "--help"], capture_output=True, text=True
    )
    assert result.returncode == 0
    assert "usage: smartdevice" in result.stdout


def test_readme_states_the_two_commands_and_ci_runs_the_test_one():
    commands = _readme_commands()
    assert len(commands) >= 2, commands
    test_command = next(c for c in commands if "pytest" in c)
    ci_lines = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert test_command in ci_lines
    assert any(line.startswith(".venv/bin/ruff check") for line in ci_lines)


def test_device_packages_never_import_tools():
    pattern = re.compile(r"^\s*(from|import)\s+tools(\.|\s|$)", re.MULTILINE)
    for package in ("smartdevice", "protocol", "urscript"):
        for path in (ROOT / package).rglob("*.py"):
            assert not pattern.search(path.read_text(encoding="utf-8")), path


def test_the_robot_side_imports_nothing_of_the_device():
    # The fake controller is a robot: it has a socket, not the device's code. The cell
    # and the benchmarks, which run the device beside it, may import both.
    pattern = re.compile(r"^\s*(from|import)\s+smartdevice(\.|\s|$)", re.MULTILINE)
    robot_side = [
        *(ROOT / "tools" / "fakeur").rglob("*.py"),
        *(ROOT / "tools" / "sim").rglob("*.py"),
        ROOT / "tools" / "deploy.py",
        ROOT / "tools" / "cli.py",
    ]
    assert len(robot_side) > 20
    for path in robot_side:
        assert not pattern.search(path.read_text(encoding="utf-8")), path


def test_protocol_stays_sans_io():
    pattern = re.compile(r"^\s*(from|import)\s+(asyncio|socket|time|selectors)\b", re.MULTILINE)
    for path in (ROOT / "protocol").rglob("*.py"):
        assert not pattern.search(path.read_text(encoding="utf-8")), path


def test_nothing_points_outside_the_repository_for_the_method():
    # The method is documented in docs/method.md; a note outside the repository is not
    # something a user of the package can read.
    assert (ROOT / "docs" / "method.md").is_file()
    pattern = re.compile(r"\bDESIGN\b|\.\./shared|shared/DESIGN")
    for folder in ("smartdevice", "protocol", "urscript", "tools", "docs", "deploy"):
        for path in (ROOT / folder).rglob("*"):
            if path.suffix in {".py", ".md", ".script", ".yaml", ".service"}:
                text = path.read_text(encoding="utf-8")
                assert not pattern.search(text), path
    assert not pattern.search((ROOT / "README.md").read_text(encoding="utf-8"))


def _public_exceptions(package) -> list[type]:
    """The exception classes the modules of ``package`` define (not their private ones)."""
    import importlib
    import pkgutil

    found = []
    for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
        if info.name.endswith("__main__"):
            continue  # runs the CLI when imported
        module = importlib.import_module(info.name)
        for value in vars(module).values():
            if (
                isinstance(value, type)
                and issubclass(value, Exception)
                and value.__module__ == info.name
                and not value.__name__.startswith("_")  # a module's own control flow
            ):
                found.append(value)
    assert found  # the walk read the package
    return found


def test_every_exception_the_device_defines_has_the_package_root():
    # A caller catches the device's errors in one place (serve's one-line exit, say).
    from smartdevice.config import YamlError
    from smartdevice.errors import SmartDeviceError

    internal = {YamlError}  # the YAML reader's, always re-raised as a ConfigError
    found = _public_exceptions(smartdevice)
    assert [e for e in found if not issubclass(e, SmartDeviceError) and e not in internal] == []


def test_every_exception_the_fake_controller_defines_has_its_root():
    import tools.fakeur
    from tools.fakeur.errors import FakeURError

    found = _public_exceptions(tools.fakeur)
    assert [e for e in found if not issubclass(e, FakeURError)] == []


#: The Markdown files a user reads: every relative link in them must resolve.
_MARKDOWN_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: The user's documents, which state figures as what they are, never as a work log.
_USER_DOCUMENTS = ["README.md", *sorted(f"docs/{p.name}" for p in (ROOT / "docs").glob("*.md"))]

#: Phrases that say who measured what when, instead of what a figure is.
_WORK_LOG = re.compile(
    r"another engineer|other engineers|this session|earlier session|fifth session"
    r"|five sessions|\btoday\b|in the same hour|2026-12-\d\d|merged main|\bissue \d+",
    re.IGNORECASE,
)


def _markdown_links(text: str) -> list[str]:
    """The targets of a Markdown text's inline links and images, outside code blocks."""
    prose = re.sub(r"^```.*?^```", "", text, flags=re.MULTILINE | re.DOTALL)
    return re.findall(r"\]\(([^)\s]+)\)", prose)


def _anchors(path: Path) -> set[str]:
    """GitHub's anchors for a Markdown file's headings (lower case, punctuation dropped)."""
    text = re.sub(r"^```.*?^```", "", path.read_text(encoding="utf-8"),
                  flags=re.MULTILINE | re.DOTALL)
    headings = re.findall(r"^#+ (.+?)\s*$", text, flags=re.MULTILINE)
    return {re.sub(r"[^\w\- ]", "", h.lower()).replace(" ", "-") for h in headings}


def test_every_relative_markdown_link_resolves():
    broken = []
    for page in _MARKDOWN_FILES:
        for target in _markdown_links(page.read_text(encoding="utf-8")):
            if re.match(r"[a-z]+:", target):
                continue  # https:, mailto: - not ours to check offline
            name, _, anchor = target.partition("#")
            path = (page.parent / name).resolve() if name else page
            if not path.exists():
                broken.append(f"{page.relative_to(ROOT)}: {target} (no such file)")
            elif anchor and path.suffix == ".md" and anchor not in _anchors(path):
                broken.append(f"{page.relative_to(ROOT)}: {target} (no such heading)")
    assert broken == []


def test_the_user_documents_read_as_documents_not_as_a_work_log():
    found = []
    for name in _USER_DOCUMENTS:
        for number, line in enumerate((ROOT / name).read_text(encoding="utf-8").splitlines(), 1):
            match = _WORK_LOG.search(line)
            if match:
                found.append(f"{name}:{number}: {match.group(0)!r}")
    assert found == []


def test_the_modules_of_tools_sim_import_each_other_in_no_circle():
    graph = package_graph("tools.sim")
    assert graph["tools.sim.arm"] >= {"tools.sim.motion", "tools.sim.pfl"}  # the walk read it
    # __main__ imports the benchmark inside a function: the walk sees lazy imports.
    assert "tools.sim.bench" in graph["tools.sim.__main__"]
    assert circle(graph) is None, " -> ".join(circle(graph))


@pytest.mark.parametrize("package", ["smartdevice", "protocol", "urscript", "tools"])
def test_no_package_has_an_import_circle(package):
    # urscript.signatures imported its manual table at the bottom of the module, which
    # imported the signature classes back from it: a circle held by the import order.
    graph = package_graph(package)
    assert len(graph) > 5  # the walk read the package
    found = circle(graph)
    assert found is None, " -> ".join(found)


def test_the_walk_reads_the_modules_split_out_of_config_and_connection():
    # config became a package (schema, reader) and connection's answers a module of
    # their own: the circle test above sees them only if the walk reads them.
    graph = package_graph("smartdevice")
    assert graph["smartdevice.config"] >= {"smartdevice.config.schema", "smartdevice.config.reader"}
    assert "smartdevice.config.schema" in graph["smartdevice.config.reader"]
    assert "smartdevice.answers" in graph["smartdevice.connection"]


#: The most lines a module of the product or the tools may have [lines]: one concern a
#: maintainer reads in a sitting. Tests are left out (tables of cases grow long).
MAX_MODULE_LINES = 600


def test_no_module_outside_the_tests_is_longer_than_a_sitting():
    sources = [
        path
        for package in ("smartdevice", "protocol", "urscript", "tools")
        for path in (ROOT / package).rglob("*.py")
    ]
    assert len(sources) > 100  # the walk read the tree
    long = {
        str(path.relative_to(ROOT)): count
        for path in sources
        if (count := len(path.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES
    }
    assert long == {}
