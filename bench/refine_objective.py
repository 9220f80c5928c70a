"""refine.objective match_best vs composite on a small configuration: validated composite per method."""
import dataclasses, sys, json
from pathlib import Path
import numpy as np, polars as pl, yaml
sys.path.insert(0, '/work/wt/refine/tests')
from tiny_config import tiny_raw
from quad.config import params_from_dict
from quad.pipeline.collect import collect
from quad.pipeline.dataset import build_dataset
from quad.pipeline.grid import best_per_node
from quad.pipeline.train import train
from quad.pipeline.optimise import optimise
from quad.pipeline.refine_rollouts import run_refine
from quad.pipeline.validate import run_validation, grid_reduction
W = Path('/tmp/robj')
raw = tiny_raw(rollouts=240, shard_size=40, duration_s=1.0, workers=2)
raw['train'].update(max_epochs=200, hidden_units=64, hidden_layers=2, patience=20, batch_size=32, threads=1)
raw['optimise'].update(iterations=300)
raw['refine'].update(rounds=2, per_node=4, random_starts=4, iterations=30, epochs=10, ensemble=3, workers=2,
                     shard_size=12, replay_rows=0)
raw['validate'].update(duration_s=1.0, workers=2, seeds=4)
params = params_from_dict(raw)
collect(params, W / 'rollouts')
ds = build_dataset(params, W / 'rollouts', workers=2)
model, _, m = train(ds, params.train, log=lambda l: None)
print('train', m['val_mse'], m['best_epoch'], flush=True)
grid = best_per_node(ds, params.grid)
opt, _ = optimise(params, grid, model, params.optimise, log=lambda l: None)
out = {}
tables = []
for obj in ('match_best', 'composite'):
    p = dataclasses.replace(params, refine=dataclasses.replace(params.refine, objective=obj))
    res = run_refine(p, ds, grid, model, opt, W / f'refine_{obj}', fingerprint_of=obj, log=lambda l: None)
    t, _ = run_validation(params, opt, model, refined=res.schedule, log=lambda l: None)
    t = t.with_columns(pl.when(pl.col('method') == 'refined').then(pl.lit(f'refined_{obj}')).otherwise(pl.col('method')).alias('method'))
    tables.append(t if obj == 'match_best' else t.filter(pl.col('method') == f'refined_{obj}'))
table = pl.concat(tables)
grid_t = table.filter(~pl.col('paper_node'))
print(grid_t.group_by('method').agg(pl.col('e_composite').mean(), pl.col('fell').sum()).sort('method'))
for meth in ('optimised', 'refined_match_best', 'refined_composite'):
    print(meth, 'vs manual', json.dumps(grid_reduction(table, meth, 'manual')))
for meth in ('refined_match_best', 'refined_composite'):
    print(meth, 'vs optimised', json.dumps(grid_reduction(table, meth, 'optimised')))
