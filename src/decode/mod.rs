//! Bus-sniffing decoders behind `dyret decode`: bytes in, one JSON object per packet or dropped span out.

pub mod xbus;
