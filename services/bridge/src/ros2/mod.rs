//! ROS 2 on Zenoh without ROS 2: the CDR encoding ([`cdr`]), the messages the bridge maps
//! ([`msgs`]), their type hashes ([`type_hash`], REP 2011) and rmw_zenoh's key expressions,
//! liveliness tokens and attachments ([`rmw`]).

pub mod cdr;
pub mod msgs;
pub mod rmw;
pub mod type_hash;
