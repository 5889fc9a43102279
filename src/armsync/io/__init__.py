"""Writing armsync's output files: one way to write a file atomically, one JSON writer,
folders written as one unit, and file names made safe.

- :mod:`armsync.io.files`: :func:`atomic_write` (every file armsync writes), :func:`write_json`
  (every JSON file), :func:`json_ready`, :func:`json_text`;
- :mod:`armsync.io.folders`: :func:`staged_folder` (a run folder built beside the old one,
  listed in ``manifest.json`` with armsync's schema and swapped in whole), the rule of what may
  be replaced (:func:`replace_problems`) and :func:`clean_leftovers`;
- :mod:`armsync.io.names`: :func:`file_component` and :func:`path_inside` for file names
  built from user text.
"""

from armsync.errors import FolderError
from armsync.io.files import (TEMP_SUFFIX, atomic_write, file_digest, is_temporary, json_ready,
                              json_text, write_json, write_text_atomic)
from armsync.io.folders import (MANIFEST, RUN_FOLDER_SCHEMA, STAGING_FILE, clean_leftovers,
                                folder_entries, manifest_problems, read_manifest,
                                refuse_unless_replaceable, register_in_manifest,
                                replace_problems, staged_folder, swap_folder, write_manifest)
from armsync.io.names import file_component, path_inside

__all__ = ["MANIFEST", "RUN_FOLDER_SCHEMA", "STAGING_FILE", "TEMP_SUFFIX", "FolderError",
           "atomic_write", "is_temporary",
           "clean_leftovers", "file_component", "file_digest", "folder_entries", "json_ready",
           "json_text", "manifest_problems", "path_inside", "read_manifest",
           "refuse_unless_replaceable", "register_in_manifest", "replace_problems",
           "staged_folder", "swap_folder", "write_json", "write_manifest", "write_text_atomic"]
