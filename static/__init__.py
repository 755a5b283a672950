"""Data folder shipped inside the baseplace package as app.static (see app/resources.py)."""
