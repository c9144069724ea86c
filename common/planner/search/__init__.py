"""One robot's search: LSHADE-COP as an ask/tell object (`lshade`, its generation steps compiled
in `lshade_kernels`), and the ranking strategy handed to it (`ranking`: Deb's rules, epsilon
levels, the cost cap)."""
