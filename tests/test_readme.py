"""The README's promises: its first Python block is a closed loop that walks, run exactly as printed;
the page stays a user's page (size, the two commands, no reference to files outside the repository)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def first_python_block(text: str) -> str:
    match = re.search(r"^```python\n(.*?)^```", text, flags=re.S | re.M)
    assert match, "README.md has no ```python block"
    return match.group(1)


def test_quickstart_walks_verbatim(tmp_path):
    """The quickstart, copied into a script as it stands, walks its plan with 0 QP failures and upright."""
    script = tmp_path / "quickstart.py"
    script.write_text(first_python_block(README.read_text()))
    run = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    done, planned = map(int, re.search(r"(\d+)/(\d+) steps", run.stdout).groups())
    assert done == planned >= 2, run.stdout


def test_quickstart_is_short_and_uses_the_robots_weights():
    code = [line for line in first_python_block(README.read_text()).splitlines() if line.strip()]
    assert len(code) <= 20, f"the quickstart grew to {len(code)} lines"
    assert "MPCParams(" not in "\n".join(code), "the weights come with the robot (MPCParams.for_robot)"


def test_readme_is_a_users_page():
    text = README.read_text()
    assert len(text.encode()) <= 12 * 1024
    two_commands = ("pip install . && jismpc walk", 'pip install ".[test]" && pytest')
    first_screen = "\n".join(text.splitlines()[:40])
    assert all(command in first_screen for command in two_commands)
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
        if not target.startswith("http"):
            assert (ROOT / target).exists(), f"README links to a missing {target}"


def anchors(markdown: str) -> set[str]:
    """GitHub's anchors of a page's headings: lower case, punctuation dropped, spaces as hyphens."""
    headings = re.findall(r"^#+ (.+)$", re.sub(r"^```.*?^```", "", markdown, flags=re.S | re.M), flags=re.M)
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in headings}


def test_links_of_readme_and_docs_resolve():
    """Every relative link of README.md and docs/*.md names a file that exists, and a heading there if it has an anchor."""
    pages = [README, *sorted((ROOT / "docs").glob("*.md"))]
    checked = 0
    for page in pages:
        for target, anchor in re.findall(r"\]\(([^)#\s]*)(?:#([^)\s]*))?\)", page.read_text()):
            if target.startswith("http"):
                continue
            path = (page.parent / target) if target else page
            assert path.exists(), f"{page.name} links to a missing {target}"
            if anchor and path.suffix == ".md":
                assert anchor in anchors(path.read_text()), f"{page.name}: no heading #{anchor} in {path.name}"
            checked += 1
    assert checked > 20


def test_docs_cite_nothing_outside_the_repository():
    """No file of the repository cites the developers' design notes outside it, which users do not have."""
    roots = [ROOT / name for name in ("README.md", "CHANGELOG.md", "docs", "jismpc", "bench", "tests", "examples")]
    files = [
        p
        for r in roots
        if r.exists()
        for p in ([r] if r.is_file() else r.rglob("*"))
        if p.is_file() and p.suffix in {".md", ".py", ".toml", ".txt"}
    ]
    assert len(files) > 20
    marker = "DESIGN" + ".md"  # not spelled out here, so this file does not cite it either
    assert not [str(p.relative_to(ROOT)) for p in files if marker in p.read_text(errors="replace")]
