"""The assistive-pair study (AssistMimic): ablations, the demo."""
