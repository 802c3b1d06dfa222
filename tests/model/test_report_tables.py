from pathlib import Path

from app.cli import main
from model.io.checkpoint import save_checkpoint
from model.sampling.guidance import guidance_form
from model.network.network import LGrasp6DNet
from model.defaults import DEFAULT_STEPS
from model.evaluation.report_tables import markdown, runs

SCENES = Path(__file__).resolve().parents[2] / "scenes"


def test_every_table_the_card_needs_is_configured():
    labels = {(r.table, r.label) for r in runs()}
    assert {t for t, _ in labels} == {"main", "forms", "delivery", "steps", "w", "fine"}
    assert {r.form_name for r in runs() if r.table == "forms"} == {"paper", "cfg", "composable", "perp", "where"}
    assert any(r.form_name == "paper" and r.w == 0.2 for r in runs() if r.table == "main"), "the paper's form keeps its rows"
    delivery = [r for r in runs() if r.table == "delivery"]
    assert {(r.oversample, r.repair, r.evaluator) for r in delivery} >= {(1, False, False), (1, True, False), (4, True, True)}
    assert {r.w for r in runs() if r.table == "w"} == {0.1, 0.2, 0.5, 1.0, 2.0}  # the paper form's scales by default
    cfg = guidance_form("cfg")
    assert {(r.form_name, r.w) for r in runs(form=cfg) if r.table == "w"} == {("cfg", w) for w in (1.0, 1.25, 1.5, 2.0, 3.0)}
    assert runs(form=cfg)[0].label == f"LGrasp6D, NPG cfg w=1.5 (DDIM-{DEFAULT_STEPS})"
    assert [(r.sampler, r.steps) for r in runs() if r.table == "steps"] == [("ddim", 10), ("ddim", 20), ("ddim", 50), ("ddim", 100), ("ddpm", None)]
    fine = [r for r in runs() if r.table == "fine"]
    assert {(r.npg, r.form_name, r.seed) for r in fine} == {(n, g, s) for s in (0, 1) for n, g in ((True, None), (True, "paper"), (False, None))}
    assert all(r.fine_grained for r in fine)


def test_markdown_marks_missing_metrics():
    run = runs()[0]
    values = {"cr": 0.5, "emd": 0.4, "cfr": None, "it_s": 0.3, "target_rate": 0.7, "confusion_rate": 0.1}
    raw = {**values, "success_rate": 0.25}
    text = markdown([(run, {**values, "success_rate": 0.6, "pairs": 3, "raw": raw})])
    assert f"| LGrasp6D, NPG paper w=0.2 (DDIM-{DEFAULT_STEPS}) | delivered | 0.6000 | 0.5000 | — | 0.4000 | — | — | 0.7000 | 0.1000 | 0.3000 | 3 |" in text
    assert f"| LGrasp6D, NPG paper w=0.2 (DDIM-{DEFAULT_STEPS}) | raw | 0.2500 | 0.5000 |" in text


def test_cli_writes_markdown_and_json(tmp_path, capsys):
    ckpt = save_checkpoint(tmp_path / "c.pt", LGrasp6DNet(384).state_dict(),
                           {"dim": 384, "T": 200, "schedule": "paper", "width": "normalized"}, "minilm")
    out = tmp_path / "tables.md"
    assert main(["tables", "--checkpoint", str(ckpt), "--data", str(SCENES), "--max-pairs", "1", "--only", "main", "--out", str(out)]) == 0
    assert "### Main table" in out.read_text() and out.with_suffix(".json").is_file()
    assert "without NPG" in capsys.readouterr().out


def test_tables_on_workers_equal_one_process(tmp_path, capsys, monkeypatch):
    import json

    ckpt = save_checkpoint(tmp_path / "c.pt", LGrasp6DNet(384).state_dict(),
                           {"dim": 384, "T": 200, "schedule": "paper", "width": "normalized"}, "minilm")
    base = ["tables", "--checkpoint", str(ckpt), "--data", str(SCENES), "--max-pairs", "2", "--only", "main"]
    from model.evaluation.evaluate import EvalWorkers

    pools = []
    opened = EvalWorkers.pool
    monkeypatch.setattr(EvalWorkers, "pool", lambda self: pools.append(self) or opened(self))
    runs = {}
    for name, extra in (("local", []), ("processes", ["--workers", "2"])):
        out = tmp_path / f"{name}.md"
        assert main([*base, *extra, "--out", str(out)]) == 0
        rows = json.loads(out.with_suffix(".json").read_text())
        runs[name] = [{k: v for k, v in r.items() if k != "it_s"} | {"raw": {k: v for k, v in r["raw"].items() if k != "it_s"}}
                      for r in rows]
    capsys.readouterr()
    assert runs["processes"] == runs["local"] and len(runs["local"]) == 3
    assert len(pools) == 1, "one set of workers (the model loaded once a worker) for the job's three configurations"
    assert main([*base, "--workers", "0"]) == 2
