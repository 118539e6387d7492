"""Whole studies: the paper's numerical example, the experiment of Sec. 6 in software, Monte Carlo campaigns."""
