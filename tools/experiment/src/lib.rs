//! # touchplan-experiment: the paper's experiments end to end (work in progress).
