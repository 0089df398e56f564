"""Trade studies: many cases of a problem, in parallel, resumable, with a report.

    from tetheropt import study
    s = study.load_study("studies/capture_envelope.toml")        # validated; every case resolved
    table = study.run(s, executor="processes", out="out/envelope")  # or "dask:local", "dask:ADDRESS"
    table.column("captured"), table.rows[0]
    study.write_report("out/envelope")                            # report.html + report.md

Study files: :mod:`tetheropt.study.spec`; executors and the study folder:
:mod:`tetheropt.study.runner`; the table and its CSV / HDF5 files: :mod:`tetheropt.study.table`;
the report: :mod:`tetheropt.study.report`.
"""

from .runner import collect, connect_dask, run, run_case
from .spec import Case, Study, StudyError, case_key, load_study
from .table import StudyTable


def write_report(study_dir):
    """Write ``report.html`` and ``report.md`` for a study folder (see :mod:`tetheropt.study.report`)."""
    from .report import write_report as _write

    return _write(study_dir)


__all__ = ["Case", "Study", "StudyError", "StudyTable", "case_key", "collect", "connect_dask", "load_study", "run",
           "run_case", "write_report"]
