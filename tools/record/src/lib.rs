//! # touchplan-record: every service of a namespace to an MCAP file (work in progress).
