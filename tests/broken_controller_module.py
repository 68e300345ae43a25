"""A user's controller module that fails while it is imported (a typo in their code)."""

raise ZeroDivisionError("division by zero at import")
