//! Far level: sort-and-sweep (being written).
