//! # touchplan-report: the paper's figures and table from recordings (work in progress).
