"""Model-predictive control of laparoscopic tools (thesis chapter 4). Work in progress."""
