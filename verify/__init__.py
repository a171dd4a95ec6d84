"""taskvet's verification side: the ``taskvet`` command, and (as they land) exact checking,
fuzzing, the 2D proxy and reports. It may import every other taskvet package; nothing imports
it but the command line.
"""
