"""Pictures of tables, fits and renders (matplotlib PNG; interactive HTML where useful)."""
