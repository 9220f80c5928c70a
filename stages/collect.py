"""DVC stage `collect`: simulate the missing shards, rebuild the rollout index, write the summary.

    python stages/collect.py PARAMS OUT_DIR SUMMARY_JSON
"""

import dataclasses
import json
import sys

from quad.config import ConfigError, load_params
from quad.pipeline.collect import CollectionError, collect
from quad.pipeline.io import write_text_atomic


def main(params_path: str, out_dir: str, summary_json: str) -> int:
    try:
        params = load_params(params_path)
        summary = collect(params, out_dir)
    except (ConfigError, CollectionError) as exc:
        print(f"collect: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    write_text_atomic(summary_json, json.dumps(dataclasses.asdict(summary), indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
