"""refine.objective match_best against composite on a small configuration, validated on paired seeds.

    python studies/refine_objective.py WORK_DIR

A collection of 240 rollouts of 1 s (tests/tiny_config.py otherwise: 3 x 3 nodes every 0.6 m/s),
a 2 x 64 network, then the refine stage's loop (2 rounds x 4 per node, 3 members) once per objective,
and the validation (4 paired seeds) of manual, reference, the optimised schedule and both refined
schedules; prints the grid mean composite per method and the reductions with CIs. Several minutes.
"""
import dataclasses
import json
import sys
from pathlib import Path

import polars as pl

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from tiny_config import tiny_raw

from quad.config import params_from_dict
from quad.methods.refine_rollouts import run_refine
from quad.study.collect import collect
from quad.study.dataset import build_dataset
from quad.study.grid import best_per_node
from quad.study.optimise import optimise
from quad.study.train import train
from quad.study.validate import grid_reduction, run_validation

W = Path(sys.argv[1])
raw = tiny_raw(rollouts=240, shard_size=40, duration_s=1.0, workers=2)
raw['train'].update(max_epochs=200, hidden_units=64, hidden_layers=2, patience=20, batch_size=32, threads=1)
raw['optimise'].update(iterations=300)
raw['refine'].update(rounds=2, per_node=4, random_starts=4, iterations=30, epochs=10, ensemble=3, workers=2,
                     shard_size=12, replay_rows=0)
raw['validate'].update(duration_s=1.0, workers=2, seeds=4)
params = params_from_dict(raw)
collect(params, W / 'rollouts')
ds = build_dataset(params, W / 'rollouts', workers=2)
model, _, m = train(ds, params.train, log=lambda line: None)
print('train', m['val_mse'], m['best_epoch'], flush=True)
grid = best_per_node(ds, params.grid)
opt, _ = optimise(params, grid, model, params.optimise, log=lambda line: None)
tables = []
for obj in ('match_best', 'composite'):
    p = dataclasses.replace(params, refine=dataclasses.replace(params.refine, objective=obj))
    res = run_refine(p, ds, grid, model, opt, W / f'refine_{obj}', fingerprint_of=obj, log=lambda line: None)
    t, _ = run_validation(params, opt, model, refined=res.schedule, log=lambda line: None)
    t = t.with_columns(pl.when(pl.col('method') == 'refined').then(pl.lit(f'refined_{obj}'))
                       .otherwise(pl.col('method')).alias('method'))
    tables.append(t if obj == 'match_best' else t.filter(pl.col('method') == f'refined_{obj}'))
table = pl.concat(tables)
grid_t = table.filter(~pl.col('paper_node'))
print(grid_t.group_by('method').agg(pl.col('e_composite').mean(), pl.col('fell').sum()).sort('method'))
for meth in ('optimised', 'refined_match_best', 'refined_composite'):
    print(meth, 'vs manual', json.dumps(grid_reduction(table, meth, 'manual')))
for meth in ('refined_match_best', 'refined_composite'):
    print(meth, 'vs optimised', json.dumps(grid_reduction(table, meth, 'optimised')))
