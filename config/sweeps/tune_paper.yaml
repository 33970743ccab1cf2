# The paper's own case, held out: paper_circle as configured (40 s, slip 0.4 from 20 s, the
# 32-35 s perturbation). Its transient adjust times are those of the paper's Table 1.
base: paper_circle
