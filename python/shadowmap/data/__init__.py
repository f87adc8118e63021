"""Human hand data: BigHand2.2M, synthetic hands, crops."""
