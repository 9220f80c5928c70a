"""Import-time set-up of the package: numba's cache folder is named by the kernel sources."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PRINT_CACHE_DIR = "import quad, numba; print(numba.config.CACHE_DIR)"
PRINT_CACHE_DIR_NUMBA_FIRST = "import numba, quad; print(numba.config.CACHE_DIR)"


def _cache_dir(package_parent: Path, env_cache: str | None = None, program: str = PRINT_CACHE_DIR) -> str:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    if env_cache is not None:
        env["NUMBA_CACHE_DIR"] = env_cache
    env["PYTHONPATH"] = str(package_parent)
    out = subprocess.run([sys.executable, "-c", program], env=env, cwd=package_parent, capture_output=True,
                         text=True, check=True)
    return out.stdout.strip()


def test_kernel_cache_folder_follows_the_kernel_sources(tmp_path):
    """An edit of a compiled module (here wbic/kernel.py, which tick_kernel calls) moves the cache to
    another folder, so no caller is served machine code compiled against the old callee."""
    copy = tmp_path / "quad"
    shutil.copytree(REPO / "quad", copy, ignore=shutil.ignore_patterns("__pycache__"))
    before = _cache_dir(tmp_path)
    assert Path(before).parent == copy / "__pycache__" and Path(before).name.startswith("numba-")
    assert _cache_dir(tmp_path) == before
    assert _cache_dir(tmp_path, program=PRINT_CACHE_DIR_NUMBA_FIRST) == before   # numba imported first
    kernel = copy / "control" / "wbic" / "kernel.py"
    kernel.write_text(kernel.read_text() + "\n# edited\n")
    after = _cache_dir(tmp_path)
    assert after != before and Path(after).parent == Path(before).parent


def test_kernel_cache_folder_respects_a_user_cache_and_is_not_nested(tmp_path):
    """A user's NUMBA_CACHE_DIR is the base; a child process that inherits the hashed folder (as
    collection workers do) resolves to the same folder, not to one nested in it."""
    copy = tmp_path / "quad"
    shutil.copytree(REPO / "quad", copy, ignore=shutil.ignore_patterns("__pycache__"))
    user = tmp_path / "cache"
    mine = _cache_dir(tmp_path, str(user))
    assert Path(mine).parent == user
    assert _cache_dir(tmp_path, mine) == mine
