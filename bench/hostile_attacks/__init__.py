"""The parts of the hostile user's tally that ``bench/hostile.py`` runs, one module each.

:mod:`.tally` holds what every part records into and the paths of the hostile targets;
:mod:`.inputs`, :mod:`.targets`, :mod:`.interruptions` and :mod:`.states` are the four parts
(the script's docstring gives each one's rule); :mod:`.reference_run` is the campaign the last
two interrupt or damage, and the comparison of a resumed directory with its uninterrupted run.
"""
