//! Measures the embedded local model's speed: prompt processing, free generation and
//! constrained tool calls, in tokens per second.
//!
//! `cargo run --release -p graspgraph-providers --features local --example local_speed`
//! (after `scripts/setup-local-model.sh`; `GRASPGRAPH_MODEL` selects another GGUF file).

use std::time::Instant;

use graspgraph_providers::{
    ChatModel, ChatRequest, LocalModel, LocalModelConfig, Message, ToolChoice, ToolSpec,
    default_model_path,
};
use serde_json::json;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let started = Instant::now();
    let mut model = LocalModel::load(LocalModelConfig::new(default_model_path()))?;
    println!(
        "load: {:.2} s ({})",
        started.elapsed().as_secs_f64(),
        model.path().display()
    );

    let story = ChatRequest {
        max_tokens: Some(128),
        ..ChatRequest::new(vec![Message::user(
            "Write a long story about a robot arm that sorts fruit on a kitchen table.",
        )])
    };
    let prompt_only = ChatRequest {
        max_tokens: Some(1),
        ..story.clone()
    };
    let first = model.complete(&prompt_only)?;
    let prompt_s = first.latency_s;
    println!(
        "prompt: {} tokens in {prompt_s:.3} s = {:.0} tokens/s",
        first.usage.prompt_tokens,
        first.usage.prompt_tokens as f64 / prompt_s
    );
    let free = model.complete(&story)?;
    println!(
        "free generation: {} tokens in {:.2} s = {:.1} tokens/s (prompt time subtracted)",
        free.usage.completion_tokens,
        free.latency_s,
        free.usage.completion_tokens as f64 / (free.latency_s - prompt_s).max(1e-9)
    );

    let names = ["orange", "apple", "yarn", "blue_box", "red_cup", "table"];
    let tool_call = ChatRequest {
        tools: vec![ToolSpec {
            name: "pick_object".into(),
            description: "Pick up the named object.".into(),
            parameters: json!({"type": "object",
                "properties": {"object_name": {"type": "string", "enum": names}},
                "required": ["object_name"]}),
        }],
        tool_choice: ToolChoice::Required,
        ..ChatRequest::new(vec![Message::user("Pick up the red cup.")])
    };
    for round in ["first (llguidance setup)", "second"] {
        let response = model.complete(&tool_call)?;
        println!(
            "tool call, {round}: {} in {:.2} s, {} completion tokens",
            response
                .message
                .tool_calls
                .first()
                .map_or("none".to_owned(), |c| format!("{} {}", c.name, c.arguments)),
            response.latency_s,
            response.usage.completion_tokens
        );
    }
    let long = ChatRequest {
        response_format: Some(graspgraph_providers::ResponseFormat {
            name: "objects".into(),
            schema: json!({"type": "object", "properties": {"objects": {"type": "array",
                "items": {"type": "string"}, "minItems": 20, "maxItems": 20}}, "required": ["objects"]}),
            strict: true,
        }),
        max_tokens: Some(200),
        ..ChatRequest::new(vec![Message::user(
            "Name twenty things found in a kitchen.",
        )])
    };
    let constrained_prompt = model.complete(&ChatRequest {
        max_tokens: Some(1),
        ..long.clone()
    })?;
    let constrained = model.complete(&long)?;
    println!(
        "constrained JSON: {} tokens in {:.2} s = {:.1} tokens/s (prompt time subtracted)",
        constrained.usage.completion_tokens,
        constrained.latency_s,
        constrained.usage.completion_tokens as f64
            / (constrained.latency_s - constrained_prompt.latency_s).max(1e-9)
    );
    Ok(())
}
