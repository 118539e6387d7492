"""Analysis: controllability, the checkable conditions of Prop. 3, metrics of a run."""
