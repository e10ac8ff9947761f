"""The README's examples run as written."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def test_readme_harness_example_runs():
    code = re.search(r"```python\n(.*?)```", README, re.S).group(1)
    exec(compile(code, "README.md", "exec"), {})


def test_readme_cli_examples_run(tmp_path):
    block = re.search(r"## Command line\n\n```bash\n(.*?)```", README, re.S).group(1)
    for line in block.splitlines():
        cmd = line.split("#")[0].strip()
        if not cmd or "FILE" in cmd:
            continue
        cmd = re.sub(r"\[.*?\]", "", cmd).split()
        if "-o" in cmd:
            cmd[cmd.index("-o") + 1] = str(tmp_path / cmd[cmd.index("-o") + 1])
        assert cmd[0] == "designer"
        p = subprocess.run([sys.executable, "-m", "designer.cli", *cmd[1:]], cwd=ROOT, capture_output=True, text=True)
        assert p.returncode == 0, (line, p.stderr)
