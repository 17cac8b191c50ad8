"""The study file of ``auvsim tune``: an optuna multi-objective study (NSGA-II or TPE) in an
SQLite file, with auvsim's record of the tune (what makes two tunes the same study, NSGA-II's
population, the batch of trials asked at once); the checks of a file before a tune writes it, its
creation with the scenario's and the paper's values as the first trials, the sampler that asks for
each trial, and the folder of the trials' sweep files. Running the trials is :mod:`.trials`'s.
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np

from ...core.errors import OutputError
from .spec import PAPER_WEIGHTS, Param, TuneSpec

STUDY_NAME = "auvsim-tune"
SPEC_ATTR = "auvsim_tune"  # the study's user attribute holding the tune's identity (TuneSpec.identity)
SQLITE_MAGIC = b"SQLite format 3\x00"


def _optuna():
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)  # the command says what happens, not optuna's log
    return optuna


def trials_dir(study_path: Path) -> Path:
    """The folder of the trials' sweep files: ``study.db`` -> ``study.db.trials/``."""
    return study_path.with_name(study_path.name + ".trials")


def trial_file(study_path: Path, number: int) -> Path:
    return trials_dir(study_path) / f"trial-{number:05d}.h5"


def is_study_file(path: Path) -> bool:
    """Whether ``path`` is an SQLite file (a study, or something else in SQLite: see
    :func:`study_names`)."""
    try:
        with open(path, "rb") as fh:
            return fh.read(16) == SQLITE_MAGIC
    except OSError:
        return False


def study_names(path: Path) -> list[str]:
    """The names of the optuna studies in the SQLite file ``path``, read without writing to it;
    ``OutputError`` when it is not an optuna storage (optuna would add its tables to it)."""
    if not is_study_file(path):
        raise OutputError(f"{path}: not a study file of auvsim tune (not an SQLite file); give another -o")
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            tables = {r[0] for r in con.execute("select name from sqlite_master where type = 'table'")}
            if not {"studies", "trials", "version_info"} <= tables:
                raise OutputError(f"{path}: an SQLite file that is not an optuna study; give another -o")
            return [r[0] for r in con.execute("select study_name from studies")]
        finally:
            con.close()
    except sqlite3.Error as exc:
        raise OutputError(f"{path}: cannot read the study file ({exc})") from None


def _storage(path: Path):
    """optuna's storage of the study file. Without a connection pool (SQLAlchemy's ``NullPool``):
    each connection is closed when optuna's session gives it back, none is left to the garbage
    collector when the storage goes (Python 3.13's sqlite3 warns of each such connection)."""
    from sqlalchemy.pool import NullPool

    optuna = _optuna()
    return optuna.storages.RDBStorage(f"sqlite:///{path.resolve()}", engine_kwargs={"poolclass": NullPool})


def load_study(path: Path):
    """The study of the file ``path`` (for ``--export`` and ``auvsim report``); ``ResultsError`` when it
    is none of auvsim's."""
    from ...core.errors import ResultsError

    if not path.is_file():
        raise ResultsError(f"{path}: no such study file")
    try:
        names = study_names(path)
    except OutputError as exc:
        raise ResultsError(str(exc)) from None
    if names != [STUDY_NAME]:
        raise ResultsError(f"{path}: not a study of auvsim tune (it holds {', '.join(map(repr, names)) or 'no study'})")
    study = _optuna().load_study(study_name=STUDY_NAME, storage=_storage(path))
    if SPEC_ATTR not in study.user_attrs:
        raise ResultsError(f"{path}: a study without auvsim tune's record ({SPEC_ATTR})")
    return study


def _sampler(spec: TuneSpec, population: int, n_existing: int):
    """The sampler that asks for trial ``n_existing``: seeded from the study's seed and that number
    (optuna's samplers keep nothing else between trials that the storage does not hold)."""
    optuna = _optuna()
    seed = (
        spec.seed
        if n_existing == 0
        else int(np.random.SeedSequence(entropy=spec.seed, spawn_key=(n_existing,)).generate_state(1)[0])
    )
    if spec.sampler == "tpe":
        return optuna.samplers.TPESampler(seed=seed)
    return optuna.samplers.NSGAIISampler(seed=seed, population_size=population)


def distribution(p: Param):
    d = _optuna().distributions
    if p.kind == "choice":
        return d.CategoricalDistribution(list(p.choices))
    if p.kind == "int":
        return d.IntDistribution(int(p.low), int(p.high), log=p.log)
    return d.FloatDistribution(float(p.low), float(p.high), log=p.log)


def _in_range(p: Param, v) -> bool:
    if p.kind == "choice":
        return v in p.choices
    return isinstance(v, (int, float)) and not isinstance(v, bool) and p.low <= v <= p.high


def check_study_file(spec: TuneSpec, path: Path, resume: bool, force: bool) -> dict | None:
    """Refuse (``OutputError``, exit 2) what ``-o`` names when it cannot take this tune, writing
    nothing: an existing file without ``--resume`` or ``--force``, a file that is not an optuna
    storage (optuna would add its tables to it), a storage of another study, a study of this
    command's scenario with other parameters, objectives, offsets, seed or sampler. Returns the
    stored record of the study that ``--resume`` goes on with (None for a new study)."""
    from ...results.runfile import check_output_path

    if not path.exists():
        check_output_path(path, False)
        return None
    if not (resume or force):
        raise OutputError(f"{path}: already exists; use --resume to go on with its study or --force to start again")
    names = study_names(path)
    if not resume:
        check_output_path(path, True)
        return None
    if names != [STUDY_NAME]:
        raise OutputError(
            f"{path}: a storage of another study ({', '.join(map(repr, names)) or 'no study'}); give another -o"
        )
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            row = con.execute(
                "select a.value_json from study_user_attributes a join studies s on a.study_id = "
                "s.study_id where s.study_name = ? and a.key = ?",
                (STUDY_NAME, SPEC_ATTR),
            ).fetchone()
        finally:
            con.close()
        stored = json.loads(json.loads(row[0])) if row else None
    except (sqlite3.Error, ValueError, TypeError) as exc:
        raise OutputError(f"{path}: cannot read the study file ({exc})") from None
    if not isinstance(stored, dict) or not isinstance(stored.get("identity"), dict):
        raise OutputError(f"{path}: a study without auvsim tune's record; give another -o")
    identity = spec.identity()
    differ = [k for k in identity if stored["identity"].get(k) != identity[k]]
    if differ:
        raise OutputError(
            f"{path}: a study of another tune (its {', '.join(differ)} differ from this command's); "
            "give the same scenario and options, or another -o"
        )
    return stored


def batch_of(spec: TuneSpec) -> int:
    """How many trials a new study asks at once (and runs side by side, :mod:`.trials`): NSGA-II's
    population, so that a batch is a generation, for TPE as well (its first ten trials are random
    anyway). The study keeps it: the trials asked depend on it, the number of workers does not."""
    return spec.population


def open_study(spec: TuneSpec, path: Path, resume: bool, force: bool):
    """Create the study file, or open it for ``--resume`` (:func:`check_study_file` first); the
    study, its storage, NSGA-II's population and the batch (:func:`batch_of`; 1 for a study made
    before trials ran side by side, as they then did). A new study is given the scenario's own
    values of the parameters as its first trial, and the paper's weights
    (:data:`.spec.PAPER_WEIGHTS`) as its second when they differ and lie in the ranges."""
    stored = check_study_file(spec, path, resume, force)
    optuna = _optuna()
    if stored is not None:
        storage = _storage(path)
        study = optuna.load_study(study_name=STUDY_NAME, storage=storage)
        return study, storage, int(stored["population"]), int(stored.get("batch", 1))
    if path.exists():  # --force: the study and its trials' sweep files go; nothing else of the folder
        import re

        path.unlink()
        folder = trials_dir(path)
        if folder.is_dir():
            for f in folder.iterdir():  # the names this module gives (trial_file), regular files only
                if re.fullmatch(r"trial-\d{5}\.h5", f.name) and f.is_file() and not f.is_symlink():
                    f.unlink()
    storage = _storage(path)
    study = optuna.create_study(study_name=STUDY_NAME, storage=storage, directions=spec.directions())
    study.set_user_attr(
        SPEC_ATTR,
        json.dumps(
            {
                "identity": spec.identity(),
                "population": spec.population,
                "batch": batch_of(spec),
                "source": spec.source,
                "text": spec.text,
                "own_offset_m": spec.own_offset_m,
                "own_values": spec.own_values,
                "duration_s": spec.base.get("duration_s"),
            }
        ),
    )
    own = {p.key: spec.own_values.get(p.key) for p in spec.params}
    if all(_in_range(p, own[p.key]) for p in spec.params):
        study.enqueue_trial(own, user_attrs={"role": "scenario"})
    paper = {k: PAPER_WEIGHTS.get(k, v) for k, v in own.items()}
    if paper != own and all(_in_range(p, paper[p.key]) for p in spec.params):
        study.enqueue_trial(paper, user_attrs={"role": "paper"})
    return study, storage, spec.population, batch_of(spec)
