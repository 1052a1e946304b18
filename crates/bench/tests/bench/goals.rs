//! The paper scenarios' own requests translated into goals with the embedded model, compared
//! with the scenarios' goals. A figure, not a target: the translation is not tuned to these
//! phrasings. Skipped with a note where the model file is absent.

use graspgraph_bench::goals::translate_scenario;
use graspgraph_cognitive::goal::LikelihoodAnswerer;
use graspgraph_providers::{LocalModel, LocalModelConfig, default_model_path};
use graspgraph_sim::scenario::Scenario;

#[test]
fn the_paper_requests_are_translated_and_the_figure_is_reported() {
    let path = default_model_path();
    if !path.is_file() {
        eprintln!(
            "SKIPPED: no local model at {}: run scripts/setup-local-model.sh (./dev test does)",
            path.display()
        );
        return;
    }
    let config = LocalModelConfig {
        context_tokens: 1024,
        ..LocalModelConfig::new(path)
    };
    let model = LocalModel::load(config).expect("the model file loads");
    let mut answerer = LikelihoodAnswerer::new(model);
    let mut rows = Vec::new();
    for scenario in Scenario::all_embedded().expect("the embedded scenarios load") {
        rows.extend(translate_scenario(&scenario, &mut answerer).expect("trials lay out"));
    }
    for row in &rows {
        eprintln!(
            "{} {} exact={} covers={} | {} | {}",
            row.scenario,
            row.configuration,
            row.exact,
            row.covers,
            row.request,
            row.outcome.replace('\n', " / ")
        );
    }
    let exact = rows.iter().filter(|r| r.exact).count();
    let covers = rows.iter().filter(|r| r.covers).count();
    eprintln!(
        "paper requests: {exact}/{} goals equal to the scenario's, {covers}/{} covering it",
        rows.len(),
        rows.len()
    );
    assert!(
        rows.len() >= 30,
        "every request of every configuration is translated"
    );
    assert!(
        rows.iter().all(|r| !r.outcome.is_empty()),
        "each gives a goal or an error message"
    );
}
