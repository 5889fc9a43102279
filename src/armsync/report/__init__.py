"""Reports: writing runs to disk and reproducing papers (tables and figures)."""
