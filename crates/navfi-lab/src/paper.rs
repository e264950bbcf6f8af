//! What the paper says each figure shows, by the shipped campaign that makes it: the left
//! column of the "paper vs navfi" page (`navfi reproduce`), whose right column is what the
//! campaign's store measured ([`crate::report::ReportFiles::findings`]). The sentences are
//! the paper's words, cut, and paraphrased where one sentence of the paper covers two
//! figures (6c, 6d, 10b); campaigns/README.md has navfi's reading of the two.

/// A figure's claim: the campaign that makes it, the figure, and the paper's words.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PaperClaim {
    /// The shipped campaign's name.
    pub campaign: &'static str,
    /// The figure, as the paper numbers it.
    pub figure: &'static str,
    /// What the paper says of it.
    pub says: &'static str,
}

/// The Grid World and drone figures' claims, in the paper's order.
pub const CLAIMS: &[PaperClaim] = &[
    PaperClaim {
        campaign: "fig4a",
        figure: "Fig. 4a",
        says: "Transient faults occurred in earlier episodes with low BERs have a negligible impact on the agent's final success rate. However, when the BER and fault injection episode are introduced beyond a certain threshold, the performance degrades quickly. Stuck-at-1 has a slightly higher impact than stuck-at-0 for the tabular approach; permanent faults have comparable impact as transient faults.",
    },
    PaperClaim {
        campaign: "fig4b",
        figure: "Fig. 4b",
        says: "Tabular values contain more 0 bits than 1 bits: the ratio is 3.18x for tabular values.",
    },
    PaperClaim {
        campaign: "fig4c",
        figure: "Fig. 4c",
        says: "The NN-based approach exhibits higher resilience to transient faults than the tabular approach. Stuck-at-0 has a negligible impact within 0.7% BER, while stuck-at-1 noticeably fails the training even with 0.2% BER.",
    },
    PaperClaim {
        campaign: "fig4d",
        figure: "Fig. 4d",
        says: "At a bit level, there are more 0s than 1 bits in the weights by 7.17x; most NN model data is centered around 0 and has a much narrower range than tabular values.",
    },
    PaperClaim {
        campaign: "fig5a",
        figure: "Fig. 5 (tabular)",
        says: "After bit-flips get injected, the cumulative rewards drop quickly; the tabular approach takes a longer time to recover or even fails to converge at the end of the training. Under stuck-at faults the agent learns across them and finally converges, although it takes longer in the beginning phase.",
    },
    PaperClaim {
        campaign: "fig5b",
        figure: "Fig. 5 (NN)",
        says: "The NN-based approach recovers from faults quickly after training several episodes; stuck-at-1 in the NN-based method destroys the convergence of the system.",
    },
    PaperClaim {
        campaign: "fig6a",
        figure: "Fig. 6a",
        says: "Both tabular and NN-based approach can finally achieve convergence (>95% success rate) after transient faults injected in the 900th episode, although the tabular method needs 2x episodes than the NN method.",
    },
    PaperClaim {
        campaign: "fig6b",
        figure: "Fig. 6b",
        says: "Extra training (1000 more episodes) doesn't bring obvious improvements for both stuck-at-0 and stuck-at-1 when BER surpasses a threshold, and may even degrade the performance.",
    },
    PaperClaim {
        campaign: "fig6c",
        figure: "Fig. 6c",
        says: "The NN-based approach converges again after transient faults at episode 900 in about half the episodes the tabular one needs.",
    },
    PaperClaim {
        campaign: "fig6d",
        figure: "Fig. 6d",
        says: "Extra training doesn't bring obvious improvements under permanent faults past a threshold BER (NN-based).",
    },
    PaperClaim {
        campaign: "fig7a",
        figure: "Fig. 7 (tabular)",
        says: "Transient-1 has a negligible effect on navigation success rate compared to Transient-M; for tabular-based inference, stuck-at-0 and stuck-at-1 have similar impacts.",
    },
    PaperClaim {
        campaign: "fig7b",
        figure: "Fig. 7 (NN)",
        says: "Transient-1 has a negligible effect compared to Transient-M; for NN-based inference, stuck-at-1 has a much more severe impact than stuck-at-0.",
    },
    PaperClaim {
        campaign: "fig10a",
        figure: "Fig. 10 (tabular)",
        says: "With adaptive exploration, almost all transient faults that happened before 800 episodes become benign, the impact of faults in the last 200 episodes is greatly mitigated, and the negative impact of permanent faults is relieved by 10%.",
    },
    PaperClaim {
        campaign: "fig10b",
        figure: "Fig. 10 (NN)",
        says: "As for the tabular agent: transient faults before episode 800 become benign, later ones are greatly mitigated, permanent faults relieved by 10%.",
    },
    PaperClaim {
        campaign: "fig11",
        figure: "Fig. 11 (tabular)",
        says: "The agent adjusts to a higher exploration rate when more transient faults are detected, and adopts a lower exploration decreasing speed when more permanent faults exist; it usually needs more episodes to converge back if adjusting to a higher exploration rate.",
    },
    PaperClaim {
        campaign: "fig11b",
        figure: "Fig. 11 (NN)",
        says: "If stuck-at-1 exists in the NN-based system, the agent tends to conduct much more exploration.",
    },
    PaperClaim {
        campaign: "fig12a",
        figure: "Fig. 12 (Grid World, tabular)",
        says: "Range-based anomaly detection: compared to no mitigation, the agent's success rate increases by 2x in Grid World.",
    },
    PaperClaim {
        campaign: "fig12a-dqn",
        figure: "Fig. 12 (Grid World, NN)",
        says: "Transient faults are injected in NN weights; compared to no mitigation, the agent's success rate increases by 2x in Grid World.",
    },
    PaperClaim {
        campaign: "fig9a",
        figure: "Fig. 9a",
        says: "Drone training: with a transient fault injected in a single random step of online training, the flight quality degrades with higher BER and later fault occurrence; stuck-at-1 faults (BER 1e-3) severely affect the drone's safe flight distance, while stuck-at-0's impact is moderate.",
    },
    PaperClaim {
        campaign: "fig9b",
        figure: "Fig. 9b (indoor-long)",
        says: "Transient faults injected in the trained policy's weights (100 repetitions a case) have similar impact trends on indoor-long and indoor-vanleer: more flight quality degradation with higher BER.",
    },
    PaperClaim {
        campaign: "fig9b-vanleer",
        figure: "Fig. 9b (indoor-vanleer)",
        says: "Faults have similar impact trends on both indoor-long and indoor-vanleer, which brings more flight quality degradation with higher BER.",
    },
    PaperClaim {
        campaign: "fig9c",
        figure: "Fig. 9c",
        says: "The input buffer is relatively immune to transient faults; transient faults in ReLU activations bring more flight distance drop than inputs; permanent faults in activations destroy the task; weights are more sensitive to transient faults than activations, a fault in a filter being multiplied across the whole feature map.",
    },
    PaperClaim {
        campaign: "fig9d",
        figure: "Fig. 9d",
        says: "The first two convolutional layers exhibit higher resiliency to transient faults (max-pooling and ReLU discard faulty values); later layers are generally more vulnerable, and the second fully-connected layer is the most vulnerable.",
    },
    PaperClaim {
        campaign: "fig9e",
        figure: "Fig. 9e",
        says: "With the same flight quality baseline, Q(1,4,11) consistently exhibits higher resilience than Q(1,7,8) and Q(1,10,5): its narrower range already captures the weights, while a flip in an MSB of Q(1,10,5) deviates further from zero.",
    },
    PaperClaim {
        campaign: "fig12b",
        figure: "Fig. 12 (drone)",
        says: "The drone's flight quality increases by 39% after the fault mitigation is applied, with a runtime overhead of less than 3%.",
    },
];

/// The claim of `campaign`'s figure, if the paper makes one.
pub fn claim(campaign: &str) -> Option<&'static PaperClaim> {
    CLAIMS.iter().find(|c| c.campaign == campaign)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_claim_names_a_shipped_campaign_once() {
        for (i, c) in CLAIMS.iter().enumerate() {
            assert!(
                crate::shipped::CAMPAIGNS
                    .iter()
                    .any(|(name, _)| *name == c.campaign),
                "{}",
                c.campaign
            );
            assert!(CLAIMS[..i].iter().all(|d| d.campaign != c.campaign));
        }
        assert_eq!(claim("fig6a").unwrap().figure, "Fig. 6a");
        assert!(claim("quickstart").is_none());
    }
}
