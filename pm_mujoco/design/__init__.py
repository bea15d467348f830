"""Design tools: excitation, identification, stability, margins and gain tuning."""
