"""The errors a study folder raises (each one line for the user, docs/study.md)."""

from __future__ import annotations

from hsc.errors import HscError


class StudyFolderError(HscError):
    """The folder is not a study folder, was made with other settings, or is in use."""


class StudyDatabaseDamaged(StudyFolderError):
    """study.sqlite does not pass SQLite's integrity check or holds values of the wrong type."""


def damaged(db: object, detail: str) -> StudyDatabaseDamaged:
    """The error for a damaged database ``db``; ``detail`` says what was found."""
    return StudyDatabaseDamaged(f"the study database {db} is damaged ({detail}); restore it from a copy "
                                "or start a new study folder")
