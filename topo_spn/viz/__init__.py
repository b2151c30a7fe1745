"""Pictures: the figures (PNG, matplotlib's headless Agg backend) and the category palette
they share with the RViz markers, in one place so that a category looks the same everywhere.

matplotlib is a plotting dependency, not a core one: the mapped-floor and synthetic-floor
figures import it only when they draw, so the demo, the mapper and the nodes load without
it; the place-grid figures (used only by ``topo-spn report``) import it at import time.
"""
