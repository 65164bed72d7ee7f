"""Pictures and reports (matplotlib, imported only when a picture is asked for)."""
