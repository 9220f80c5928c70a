"""DVC stage `robust_baselines`: the equal-budget tuners on the robust objective, every rollout disturbed.

    python stages/robust_baselines.py PARAMS ROBUST_Q_PARQUET OUT_DIR

quad.methods.robust_baselines; ROBUST_Q_PARQUET (robust_tune's table) gives each node's yardstick,
the manual Q's predicted composite. Writes OUT_DIR/tuned_q.parquet, curves.parquet, evaluations/.
"""

import sys
from pathlib import Path

from quad.stage import run_stage


def main(params_path: str, robust_q: str, out_dir: str) -> None:
    from quad.config import load_params
    from quad.methods.robust_baselines import run_robust_baselines
    from quad.store.io import TABLE_MAX_BYTES, read_parquet_input, write_parquet_atomic
    from quad.store.lock import DirectoryLock

    with DirectoryLock(out_dir, stage="robust_baselines"):
        params = load_params(params_path)
        table = read_parquet_input(robust_q, what="robust Q table", max_bytes=TABLE_MAX_BYTES)
        tuned, curves = run_robust_baselines(params, table, out_dir,
                                             log=lambda line: print(line, file=sys.stderr, flush=True))
        write_parquet_atomic(tuned, Path(out_dir) / "tuned_q.parquet")
        write_parquet_atomic(curves, Path(out_dir) / "curves.parquet")


if __name__ == "__main__":
    sys.exit(run_stage("robust_baselines", main, __doc__))
