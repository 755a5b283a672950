"""Data folder shipped inside the baseplace package as app.robots (see app/resources.py)."""
