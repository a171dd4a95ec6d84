"""``python -m verify`` runs the taskvet command."""

from verify.cli import main_entry

main_entry()
