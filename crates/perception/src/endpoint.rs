//! [`EndpointVlm`]: a real vision-language model behind any chat client of the providers crate
//! (an OpenAI-compatible endpoint: OpenRouter, vLLM, Ollama, llama.cpp's server).
//!
//! Each query is one single-turn exchange (no chat history, as in the paper): the query's system
//! prompt, then the user prompt with the camera image as a PNG. For models that answer in pixels
//! of the smart-resized image (Qwen2.5-VL), the image is sent already resized to that size, so the
//! server's own resize is the identity and the answer's coordinates map back exactly.

use crate::vlm::{CoordinateConvention, ModelProfile, Vlm, VlmError, VlmQuery, smart_resize};
use graspgraph_providers::{ChatModel, ChatRequest, Message};
use graspgraph_types::Frame;
use image::imageops::FilterType;
use std::io::Cursor;

/// A VLM reached through a [`ChatModel`].
#[derive(Debug)]
pub struct EndpointVlm<M> {
    model: M,
    profile: ModelProfile,
}

impl<M: ChatModel> EndpointVlm<M> {
    /// Wraps a chat client; `profile` says how the model writes coordinates
    /// (e.g. [`ModelProfile::qwen2_5_vl`]).
    pub fn new(model: M, profile: ModelProfile) -> Self {
        Self { model, profile }
    }

    /// The PNG sent for a frame: resized to the smart-resized size for pixel-coordinate models.
    fn encode(&self, frame: &Frame) -> Result<Vec<u8>, VlmError> {
        let (w, h) = frame.rgb.dimensions();
        let resized = match self.profile.coordinates {
            CoordinateConvention::SmartResizedPixels {
                factor,
                min_pixels,
                max_pixels,
            } => {
                let (rw, rh) = smart_resize(w, h, factor, min_pixels, max_pixels);
                ((rw, rh) != (w, h))
                    .then(|| image::imageops::resize(&frame.rgb, rw, rh, FilterType::Triangle))
            }
            CoordinateConvention::Normalised1000 => None,
        };
        let mut png = Vec::new();
        resized
            .as_ref()
            .unwrap_or(&frame.rgb)
            .write_to(&mut Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(|e| VlmError::Encode(e.to_string()))?;
        Ok(png)
    }
}

/// Answer budget per query kind, tokens.
fn max_tokens(query: &VlmQuery) -> u32 {
    match query {
        VlmQuery::Presence { .. } => 8,
        VlmQuery::Boxes { objects } => 64 + 48 * objects.len() as u32,
        VlmQuery::Point { .. } => 96,
        VlmQuery::Vqa { .. } => 256,
    }
}

impl<M: ChatModel> Vlm for EndpointVlm<M> {
    fn profile(&self) -> &ModelProfile {
        &self.profile
    }

    fn ask(&mut self, query: &VlmQuery, frame: &Frame) -> Result<String, VlmError> {
        let prompt = query.prompt();
        let png = self.encode(frame)?;
        let mut request = ChatRequest::new(vec![
            Message::system(prompt.system),
            Message::user_with_image(prompt.user, png),
        ]);
        request.temperature = Some(0.0);
        request.max_tokens = Some(max_tokens(query));
        let response = self.model.complete(&request).map_err(|e| VlmError::Model {
            model: self.model.name(),
            detail: e.to_string(),
        })?;
        Ok(response.message.text_content())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parse::parse_boxes;
    use crate::synth::SynthScene;
    use graspgraph_providers::{ChatResponse, ContentPart, ProviderError, Usage};

    /// A chat model answering from a script and keeping the requests it got.
    struct Scripted {
        answers: Vec<Result<String, ProviderError>>,
        requests: Vec<ChatRequest>,
    }

    impl ChatModel for Scripted {
        fn complete(&mut self, request: &ChatRequest) -> Result<ChatResponse, ProviderError> {
            self.requests.push(request.clone());
            let text = self.answers.remove(0)?;
            Ok(ChatResponse {
                message: Message::assistant(text),
                usage: Usage::default(),
                latency_s: 0.0,
                model: "scripted".into(),
            })
        }
        fn name(&self) -> String {
            "scripted".into()
        }
    }

    #[test]
    fn one_turn_with_system_prompt_and_resized_image() {
        let frame = SynthScene::table_with(0.0, vec![]).frames(0.0, 1).remove(0);
        let model = Scripted {
            answers: vec![Ok(
                r#"[{"bbox_2d": [0, 0, 476, 308], "label": "table"}]"#.into()
            )],
            requests: Vec::new(),
        };
        let mut vlm = EndpointVlm::new(model, ModelProfile::qwen2_5_vl());
        let query = VlmQuery::Boxes {
            objects: vec!["table".into()],
        };
        let answer = vlm.ask(&query, &frame).expect("scripted answer");
        let request = &vlm.model.requests[0];
        assert_eq!(request.messages.len(), 2, "no chat history");
        assert_eq!(request.messages[0].text_content(), query.prompt().system);
        let png = request.messages[1]
            .content
            .iter()
            .find_map(|p| match p {
                ContentPart::ImagePng(png) => Some(png.clone()),
                ContentPart::Text(_) => None,
            })
            .expect("image part");
        let sent = image::load_from_memory(&png).expect("png");
        // 486×300 is sent as Qwen2.5-VL's processor would resize it.
        assert_eq!((sent.width(), sent.height()), (476, 308));
        let boxes = parse_boxes(&answer, vlm.profile(), 486, 300).expect("box");
        assert_eq!(boxes[0].bbox_px, [0.0, 0.0, 486.0, 300.0]);
    }

    #[test]
    fn provider_failures_become_vlm_errors() {
        let frame = SynthScene::table_with(0.0, vec![]).frames(0.0, 1).remove(0);
        let model = Scripted {
            answers: vec![Err(ProviderError::Unsupported {
                provider: "scripted".into(),
                message: "no images".into(),
            })],
            requests: Vec::new(),
        };
        let mut vlm = EndpointVlm::new(model, ModelProfile::qwen3_vl());
        let err = vlm
            .ask(
                &VlmQuery::Presence {
                    object: "apple".into(),
                },
                &frame,
            )
            .expect_err("the provider failed");
        assert!(matches!(err, VlmError::Model { ref model, .. } if model == "scripted"));
    }
}
