//! What the VLM labeller sends and gets back, without the network: prompt templates and
//! examples ([`prompts`]), the chat-completion request, its cache key and batch lines
//! ([`request`]), long demos in overlapping chunks and their labels merged ([`chunks`]), and
//! segment lists extracted from replies ([`reply`]).

pub mod chunks;
pub mod prompts;
pub mod reply;
pub mod request;
