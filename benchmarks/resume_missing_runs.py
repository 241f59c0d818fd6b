"""Finish a study from a committed catalogue: run, with the code on PYTHONPATH, only the runs
whose id has no row in RESULTS/<study>/catalogue.sqlite, and record them there.

`semiflex study run` recomputes a run whose HDF5 file is missing (nothing is lost that way);
the catalogues in docs/data/reproduction_full/ are committed without their run files, so a
new machine would recompute everything. This driver keeps the catalogued metrics and runs the
rest. The run ids hash the code identity, so run it with the code that computed the catalogue
(e.g. a worktree of commit 828ecb5 for Figs. 3 and 5):

    git worktree add ../frozen 828ecb5
    mkdir -p R/fig5_5 && cp docs/data/reproduction_full/fig5_5/catalogue.sqlite R/fig5_5/
    (cd ../frozen && PYTHONPATH=src python ../main/benchmarks/resume_missing_runs.py \
        studies/fig5_5.toml full ../main/R 2)

Arguments: STUDY_FILE PRESET RESULTS WORKERS. The runs of φ = −π/4 go first (Fig. 5.5)."""
import sys, time
from pathlib import Path
from semiflex.study import load_study, run_task, _as_dict, code_version
from semiflex.catalogue import Catalogue
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor, as_completed

def main(study_path, preset, results, workers):
    st = load_study(study_path, preset)
    root = Path(results) / st.name
    (root / "runs").mkdir(parents=True, exist_ok=True)
    with Catalogue(root / "catalogue.sqlite") as cat:
        have = {r["id"] for r in cat.rows(st.name)}
    todo = [r for r in st.runs if r.id not in have]
    todo.sort(key=lambda r: "−" not in str(r.point))
    print(code_version(), st.name, len(st.runs), "runs,", len(todo), "missing", flush=True)
    by = {r.id: r for r in todo}
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
        futs = [ex.submit(run_task, _as_dict(r), str(root / "runs")) for r in todo]
        for f in as_completed(futs):
            rec = f.result(); r = by[rec["id"]]
            with Catalogue(root / "catalogue.sqlite") as cat:
                cat.record(rec["id"], st.name, r.point, {"config": r.config, "task": r.task, "options": r.task_options},
                           rec["status"], reason=rec["reason"], metrics=rec["metrics"], wall_s=rec["wall_s"], h5=rec["h5"])
            print(time.strftime("%H:%M:%S"), rec["status"], r.point, round(rec["wall_s"] or 0, 1), flush=True)

if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]))
