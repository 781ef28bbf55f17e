"""Layer 4, routing: the route graph, crossing points, realisation and rounding, the route data,
the TCP route planner, and MOVES programs from routes. Uses ``graphs/`` for the graph search."""
